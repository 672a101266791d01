"""JSON Schemas of the artifacts' metadata files, checked with `jsonschema` before any field is used.

Every artifact kind (`softarm_fem.provenance.ArtifactKind`) declares the fields its loader reads, with their types
and ranges, as a JSON Schema (draft 2020-12); `check_artifact` validates a metadata file against it after its
header and digest, so a field that is missing, mistyped or out of range is one line naming the file and the field
(a JSON path such as `$.rates[0].lead`), never a traceback later. A "number" here is a *finite* number: Python's
JSON reader accepts `NaN` and `Infinity`, the schemas do not. Fields a loader does not read (reports, versions)
are left open, so a report may record NaN.

The helpers build the schemas the artifact modules declare: `number` (finite, with bounds), `integer`, `array`,
`obj` (an object with required properties), `SHA256`, `NAME`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from softarm_fem.errors import DamagedFileError

if TYPE_CHECKING:
    from jsonschema.exceptions import ValidationError


def _finite_number(checker: Any, instance: object) -> bool:
    if isinstance(instance, bool) or not isinstance(instance, int | float):
        return False
    try:
        return math.isfinite(instance)
    except OverflowError:  # an int too large for a float is no number a field can hold
        return False


@functools.cache
def validator_class() -> Any:
    """Draft 2020-12 with finite numbers (jsonschema imported on first use: it costs the CLI's start ~0.1 s)."""
    import jsonschema

    types = jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("number", _finite_number)
    return jsonschema.validators.extend(jsonschema.Draft202012Validator, type_checker=types)


SHA256: dict[str, Any] = {"type": "string", "pattern": "^[0-9a-f]{64}$"}
"""A recorded SHA-256: 64 lowercase hex digits (null or missing is damage, never "skip the check")."""

SPEC_HASH: dict[str, Any] = {"type": "string", "pattern": "^[0-9a-f]{16}$"}
"""An arm's `ArmSpec.spec_hash`: 16 lowercase hex digits."""

NAME: dict[str, Any] = {"type": "string", "minLength": 1, "maxLength": 200}
"""A short non-empty name."""


def number(
    minimum: float | None = None,
    maximum: float | None = None,
    exclusive_minimum: float | None = None,
    exclusive_maximum: float | None = None,
) -> dict[str, Any]:
    """A finite number, with the bounds given."""
    out: dict[str, Any] = {"type": "number"}
    for key, value in (
        ("minimum", minimum),
        ("maximum", maximum),
        ("exclusiveMinimum", exclusive_minimum),
        ("exclusiveMaximum", exclusive_maximum),
    ):
        if value is not None:
            out[key] = value
    return out


def integer(minimum: int | None = None, maximum: int | None = None) -> dict[str, Any]:
    """An integer, with the bounds given."""
    return {**number(minimum, maximum), "type": "integer"}


def array(items: Mapping[str, Any], length: int | None = None, min_items: int = 0, max_items: int = 10**6) -> dict:
    """A list of `items`: exactly `length` of them, or between `min_items` and `max_items`."""
    if length is not None:
        min_items = max_items = length
    return {"type": "array", "items": dict(items), "minItems": min_items, "maxItems": max_items}


def obj(properties: Mapping[str, Mapping[str, Any]], optional: tuple[str, ...] = ()) -> dict[str, Any]:
    """An object holding `properties` (each required unless named in `optional`; other keys allowed)."""
    return {
        "type": "object",
        "properties": {k: dict(v) for k, v in properties.items()},
        "required": [k for k in properties if k not in optional],
    }


def check_schema(meta: object, schema: Mapping[str, Any], path: str | Path, remedy: str) -> None:
    """Refuse `meta` unless it is valid against `schema`, naming the first (most relevant) wrong field.

    Raises:
        DamagedFileError: `path`, the field's JSON path, what it holds and what was expected, and `remedy`.
    """
    from jsonschema.exceptions import best_match

    error = best_match(validator_class()(dict(schema)).iter_errors(meta))
    if error is None:
        return
    if error.validator == "required":
        present = error.instance if isinstance(error.instance, Mapping) else {}
        missing = next(k for k in error.validator_value if k not in present)
        raise DamagedFileError(
            f"{path}: field {error.json_path}.{missing} is missing: damaged or written by another program; {remedy}"
        )
    try:
        held = repr(error.instance)
    except ValueError:  # an int of more digits than Python prints
        held = "a number too long to print"
    held = held if len(held) <= 80 else f"{held[:77]}..."
    raise DamagedFileError(
        f"{path}: field {error.json_path} is wrong ({_expected(error)}; it holds {held}): damaged or written by "
        f"another program; {remedy}"
    )


def _expected(error: ValidationError) -> str:
    """What the schema wanted, in words."""
    value = error.validator_value
    if error.validator == "type":
        return f"expected {'a finite number' if value == 'number' else value}"
    if error.validator == "pattern":
        return "expected a SHA-256 (64 hex digits)" if value == SHA256["pattern"] else f"expected to match {value}"
    words = {
        "minimum": ">=",
        "maximum": "<=",
        "exclusiveMinimum": ">",
        "exclusiveMaximum": "<",
        "minItems": "at least this many items:",
        "maxItems": "at most this many items:",
        "minLength": "at least this many characters:",
        "maxLength": "at most this many characters:",
    }
    if error.validator in words:
        return f"expected {words[str(error.validator)]} {value}"
    if error.validator == "enum":
        return f"expected one of {', '.join(map(repr, value))}"
    return str(error.message)


__all__ = ["NAME", "SHA256", "SPEC_HASH", "array", "check_schema", "integer", "number", "obj", "validator_class"]
