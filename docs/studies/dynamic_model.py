"""The study behind the "scored as a model" block of docs/modelling.md: the dynamic reduced model of the default arm
on held-out FE transients, and its error by cause.

    softarm calibrate --out DIR                                    # the static reduced model
    softarm calibrate --in-time --reduced DIR/reduced --out DIR    # the model in time, fitted and scored
    softarm calibrate --in-time --reduced DIR/reduced --swing-axes radial --out RADIAL   # the other swing axes
    python docs/studies/dynamic_model.py --calibration DIR/calibration_time.json --out docs/dynamic_model.json \
        --alternative "swing axes radial=RADIAL/calibration_time.json" --page docs/modelling.md --readme README.md

With ``--json docs/dynamic_model.json --page docs/modelling.md --readme README.md`` instead of ``--calibration`` it
rewrites the blocks from the published JSON (`validation.studies.calibration.model_page`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

PRIVATE = ("artifact", "static_artifact")  # this machine's paths: not part of the published numbers


def main(argv: list[str] | None = None) -> int:
    from softarm_fem.provenance import write_json
    from validation.studies.calibration.model_page import README_BEGIN, README_END, page, readme, splice

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibration", type=Path, help="calibration_time.json of `softarm calibrate --in-time`")
    ap.add_argument("--out", type=Path, help="where to publish it (docs/dynamic_model.json)")
    ap.add_argument("--json", type=Path, help="a published JSON to write the page from")
    ap.add_argument("--page", type=Path, help="the page whose generated block to rewrite (docs/modelling.md)")
    ap.add_argument("--readme", type=Path, help="the README whose dynamic-model block to rewrite")
    ap.add_argument(
        "--alternative",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="with --calibration: another calibration_time.json of the same arm to compare with (repeatable)",
    )
    args = ap.parse_args(argv)

    def published(path: Path) -> dict[str, Any]:
        doc = {k: v for k, v in json.loads(path.read_text()).items() if k not in PRIVATE}
        if "score" not in doc:
            ap.error(f"{path} has no model score: run softarm calibrate --in-time without --no-score")
        return doc

    if args.calibration is not None:
        doc = published(args.calibration)
        for item in args.alternative:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                ap.error(f"--alternative {item!r} must be NAME=FILE")
            doc.setdefault("alternatives", {})[name] = published(Path(path))
        if args.out is not None:
            write_json(args.out, doc)
    elif args.json is not None:
        doc = json.loads(args.json.read_text())
    else:
        ap.error("give --calibration or --json")
    if args.page is not None:
        args.page.write_text(splice(args.page.read_text(), page(doc)))
    if args.readme is not None:
        args.readme.write_text(splice(args.readme.read_text(), readme(doc), README_BEGIN, README_END))
    return 0


if __name__ == "__main__":
    sys.exit(main())
