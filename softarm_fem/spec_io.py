"""Writing an arm description back to TOML, in the layout of `arms/default.toml`, so that `load_arm` reads it back
as the same arm (the same `ArmSpec.spec_hash`).

Every field is written, with its unit in a comment. Floats are written with `repr`, the shortest text that parses
back to the same double, so nothing is rounded on the way out; `tomllib` reads such text to the same value.
Used by `softarm identify` to write the identified arm.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from softarm_fem.provenance import write_atomic
from softarm_fem.spec import ArmSpec

# (field, comment) per table, in the order of arms/default.toml; a comment starts with the unit in brackets
_TOP = (
    ("name", ""),
    ("pressure_min", "[Pa] gauge"),
    ("pressure_max", "[Pa] gauge"),
    ("area_scale", "[-] per-chamber chamber-area deviation (manufacturing)"),
    ("modulus_scale", "[-] per-chamber wall-modulus deviation"),
    ("tip_mass", "[kg] end-effector mount carried at the tip besides the payload"),
)
_SEGMENT = (
    ("active_length", "[m] chambered length at zero pressure"),
    ("base_length", "[m] uninflated section below the chambers"),
    ("cap_length", "[m] uninflated section above the chambers"),
    ("outer_radius", "[m]"),
    ("chamber_radius", "[m]"),
    ("chamber_offset", "[m] b: chamber centre to module axis"),
    ("chamber_angles", "[rad] from the arm's local +x axis"),
)
_TABLES: tuple[tuple[str, tuple[tuple[str, str], ...], str], ...] = (
    (
        "material",
        (
            ("shear_modulus", "[Pa] mu, relaxed, incompressible Neo-Hookean"),
            ("density", "[kg/m^3]"),
            ("damping_ratio", "[-] for dynamic runs only (Kelvin-Voigt on the bending rates)"),
            ("prony_moduli", "[-] g_i relative to the instantaneous modulus; each in [0, 1), sum < 1"),
            ("prony_times", "[s] tau_i, one per g_i"),
        ),
        "",
    ),
    ("connector", (("length", "[m]"), ("mass", "[kg]")), ""),
    (
        "mounting",
        (
            ("base_position", "[m] base centre in the world frame"),
            ("base_rotation", "[-] rows of the rotation arm local (z = rest axis) -> world"),
            ("gravity", "[m/s^2] world frame"),
        ),
        "",
    ),
    (
        "actuation",
        (
            ("time_constant", "[s] first-order pressure response of valve + tube (0: instantaneous)"),
            ("max_rate", "[Pa/s] largest rate of change of a chamber pressure"),
            ("dead_time", "[s] transport delay valve -> chamber"),
        ),
        "What the lab's arm has in time (not used by the static FE model).",
    ),
    (
        "sensing",
        (
            ("noise", "[m] standard deviation of each tip coordinate"),
            ("latency", "[s] sample taken -> sample available to the controller"),
            ("rate", "[Hz] samples at t_k = k / rate"),
            ("seed", "[-] integer >= 0, seed of the noise sequence"),
        ),
        "",
    ),
    ("control", (("period", "[s] a new pressure command every period (zero-order hold)"),), ""),
)
_COMMENT_COLUMN = 32  # comments start in this column where the value leaves room


def arm_to_toml(spec: ArmSpec, header_comments: Sequence[str] = ()) -> str:
    """The whole arm description as TOML text that `load_arm` reads back to an arm with the same `spec_hash`.

    Args:
        spec: the arm.
        header_comments: lines written as `# ...` comments at the top (where the arm came from, say); a line may
            itself contain newlines.

    Returns:
        The TOML text (ends with a newline). Two identical modules are written as one `[segment]` table, two that
        differ as two `[[segments]]` tables.
    """
    lines = [f"# {line}".rstrip() for text in header_comments for line in str(text).splitlines() or [""]]
    if lines:
        lines.append("")
    lines.append("# Units are SI (m, Pa, kg, rad, m/s^2, s, Hz). Chamber order for every per-chamber list: segment 1")
    lines.append("# chambers 1..3, then segment 2 chambers 1..3.")
    lines += _fields(spec, _TOP, tables=("segments", *(t for t, _, _ in _TABLES)))
    seg_a, seg_b = spec.segments
    if seg_a == seg_b:
        lines += ["", "# One [segment] table applies to both modules.", "[segment]", *_fields(seg_a, _SEGMENT)]
    else:
        for k, seg in enumerate(spec.segments):
            lines += ["", f"# module {k + 1} ({'base' if k == 0 else 'tip'} side)", "[[segments]]"]
            lines += _fields(seg, _SEGMENT)
    for table, fields, comment in _TABLES:
        lines.append("")
        if comment:
            lines.append(f"# {comment}")
        lines += [f"[{table}]", *_fields(getattr(spec, table), fields)]
    return "\n".join(lines) + "\n"


def write_arm(path: str | Path, spec: ArmSpec, header_comments: Sequence[str] = ()) -> Path:
    """Write `arm_to_toml(spec, header_comments)` to `path` atomically (temporary file, then rename)."""
    return write_atomic(path, arm_to_toml(spec, header_comments))


def _fields(obj: Any, fields: tuple[tuple[str, str], ...], tables: Sequence[str] = ()) -> list[str]:
    """`name = value  # comment` lines of the fields of `obj` (a dataclass) that are not `tables` of their own."""
    names = {f.name for f in dataclasses.fields(obj)} - set(tables)
    missing = names - {name for name, _ in fields}
    assert not missing, f"{type(obj).__name__} fields {sorted(missing)} have no place in the TOML layout"
    out = []
    for name, comment in fields:
        text = f"{name} = {_value(getattr(obj, name))}"
        if comment:
            text = f"{text.ljust(_COMMENT_COLUMN - 2)}  # {comment}"
        out.append(text)
    return out


def _value(value: Any) -> str:
    """One TOML value: a float by `repr` (exact round trip), an int, a string, or a (nested) array."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        assert text not in ("inf", "-inf", "nan"), "a validated spec holds finite numbers only"
        return text
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} to TOML")


def _string(text: str) -> str:
    """A TOML basic string: quote, backslash and the control characters TOML forbids raw are escaped."""
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ch == "\t" or (ord(ch) >= 0x20 and ord(ch) != 0x7F):
            out.append(ch)
        else:
            out.append(f"\\u{ord(ch):04x}")
    return '"' + "".join(out) + '"'


__all__ = ["arm_to_toml", "write_arm"]
