"""The study behind docs/residual_in_time.md: residual RL in time on a model-based prior, on the default arm.

Runs on the project's public API, after the commands in docs/residual_in_time.md have trained the policies and
evaluated them with ``softarm evaluate --time --json``:

    python docs/studies/residual_in_time.py --calibration DIR --evaluation EVAL.json [--evaluation E2.json=TAG] \
        --policy DIR [--policy DIR ...] --efficiency DIR [--efficiency DIR ...] --out docs/residual_in_time.json

It adds what the evaluation does not compute: each policy's MAE on the same moving targets on its own training
level (the sim-to-sim gap in time: FE in time minus training level) and, for the runs named by ``--efficiency``, the
env steps to 5 mm and to 2 mm on the FE in time (bisection over their checkpoints,
`validation.studies.training_in_time.efficiency.time_crossings`). With ``--page`` it writes the generated block of
docs/residual_in_time.md from the JSON alone.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

BEGIN, END = "<!-- BEGIN GENERATED: residual_in_time -->", "<!-- END GENERATED: residual_in_time -->"
README_BEGIN = "<!-- BEGIN residual-in-time: written by docs/studies/residual_in_time.py --page from its JSON -->"
README_END = "<!-- END residual-in-time -->"
THRESHOLDS_MM = (5.0, 2.0)
TARGET_MAE_MM = 1.5  # [mm] RRL on the model-based prior, moving circle and Viviani at 10 Hz, every payload
TARGET_MARGIN = 0.25  # [-] ... and this fraction below the best model-based controller of the same cell
TARGET_FIXED_MM = 0.3  # [mm] fixed targets over the last second
TARGET_GAP_MM = 0.5  # [mm] the sim-to-sim gap in time


def study(args: argparse.Namespace) -> dict[str, Any]:
    """The gap rows and the efficiency crossings of the policies, beside the evaluation's rows."""
    from fidelity_levels.registry import make_level
    from softarm_fem import default_arm
    from training.policy import load_policy
    from validation.studies.evaluation.in_time.run import TimeEvaluationConfig
    from validation.studies.evaluation.policies import policy_name
    from validation.studies.training_in_time.efficiency import time_crossings
    from validation.studies.training_in_time.ladder import ladder_config, training_level_mae

    spec = default_arm()
    rows = []
    for item in args.evaluation:  # FILE, or FILE=SUFFIX: its learned controllers' names get " (SUFFIX)"
        path, _, suffix = item.partition("=")
        for r in json.loads(Path(path).read_text())["rows"]:
            learned = r["controller"].startswith(("rrl", "rl"))
            rows.append({**r, "controller": f"{r['controller']} ({suffix})" if suffix and learned else r["controller"]})
    if args.reuse is not None:  # the gaps and crossings of an earlier run of this script, beside new evaluations
        earlier = json.loads(Path(args.reuse).read_text())
        return {"evaluation_rows": rows, **{k: earlier[k] for k in ("training_level_mae", "efficiency")}}
    level = make_level("reduced_time", spec, str(Path(args.calibration) / "reduced_time"))
    cfg = ladder_config(TimeEvaluationConfig(), spec, [])
    gaps = []

    def named(policy: Any) -> str:  # as the evaluation's rows name it (a randomised run tagged "randomised")
        name = policy_name(policy.config.env.prior)
        return f"{name} (randomised)" if policy.config.env.randomisation is not None else name

    for d in args.policy:
        policy = load_policy(d, spec)
        name = named(policy)
        for (traj, g), mae in training_level_mae(policy, level, spec, cfg).items():
            gaps.append({"policy": name, "trajectory": traj, "payload_g": g, "train_mae_mm": mae})
    efficiency = []
    for d in args.efficiency:
        policy = load_policy(d, spec)
        crossings = time_crossings(d, spec, THRESHOLDS_MM, 2, level=level, log=print)
        curve = json.loads((Path(d) / "learning_curve.json").read_text())
        efficiency.append(
            {
                "policy": named(policy),
                "observation": policy.config.env.observation,
                "budget_env_steps": int(curve[-1]["env_steps"]),
                "wall_s": float(curve[-1]["wall_s"]),
                **{f"steps_to_{t:g}mm": c.interval for t, c in zip(THRESHOLDS_MM, crossings, strict=True)},
                "evaluated": [{"env_steps": e.env_steps, "mae_mm": e.mae_mm} for e in crossings[0].evaluated],
            }
        )
    return {"evaluation_rows": rows, "training_level_mae": gaps, "efficiency": efficiency}


def _rows(doc: dict[str, Any], **match: Any) -> list[dict[str, Any]]:
    return [r for r in doc["evaluation_rows"] if all(r.get(k) == v for k, v in match.items())]


def _span(values: list[float]) -> str:
    return "–" if not values else f"{min(values):.2f}–{max(values):.2f}"


def page(doc: dict[str, Any]) -> list[str]:
    """The generated block: the tracking table, the targets met or missed, the gap and the efficiency."""
    moving = _rows(doc, task="moving", plant="fem_time", effects="all", payload_told=True)
    controllers = list(dict.fromkeys(r["controller"] for r in moving))
    trajectories = list(dict.fromkeys(r["trajectory"] for r in moving))
    payloads = sorted({r["payload_g"] for r in moving})
    lines = [BEGIN, "", "Moving targets on the FE in time at 10 Hz, MAE over the lap [mm] (payload told):", ""]
    header = ["controller", *[f"{t} {g:g} g" for t in trajectories for g in payloads]]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    cell = {(r["controller"], r["trajectory"], r["payload_g"]): r["mae_mm"] for r in moving}
    for c in controllers:
        values = [cell.get((c, t, g)) for t in trajectories for g in payloads]
        lines.append("| " + " | ".join([c, *("–" if v is None else f"{v:.2f}" for v in values)]) + " |")
    lines.append("")
    # the targets of residual RL on the model-based prior, each cell against the best model-based controller there
    verdicts = []
    from validation.studies.evaluation.registry import CONTROLLERS as KNOWN

    def base(name: str) -> str:  # "rrl_ff_integral (randomised)" -> "rrl_ff_integral"
        return name.split(" ")[0]

    for c in (c for c in controllers if c.startswith("rrl_ff")):
        mine = [(t, g, cell[(c, t, g)]) for t in trajectories for g in payloads if (c, t, g) in cell]
        best = {
            (t, g): min((cell[(b, t, g)], b) for b in controllers if not KNOWN[base(b)].learned and (b, t, g) in cell)
            for t, g, _ in mine
        }
        worst = max(v for *_, v in mine)
        margin = min(1.0 - v / best[(t, g)][0] for t, g, v in mine)
        names = sorted({b for _, b in best.values()})
        verdicts += [
            f"- {c} ≤ {TARGET_MAE_MM:g} mm on both moving targets at every payload: "
            f"{'met' if worst <= TARGET_MAE_MM else 'MISSED'} (worst {worst:.2f} mm).",
            f"- {c} ≥ {100 * TARGET_MARGIN:.0f} % below the best model-based controller of the same cell "
            f"({', '.join(names)}): {'met' if margin >= TARGET_MARGIN else 'MISSED'} (smallest margin "
            f"{100 * margin:+.0f} %; negative: worse than it).",
        ]
        fixed = _rows(doc, task="points", plant="fem_time", effects="all", controller=c, payload_told=True)
        settled = [r["mae_mm"] for r in fixed]  # a fixed target's MAE is over the episode's last second
        if settled:
            verdicts.append(
                f"- {c} on fixed targets ≤ {TARGET_FIXED_MM:g} mm over the last second: "
                f"{'met' if max(settled) <= TARGET_FIXED_MM else 'MISSED'} ({_span(settled)} mm)."
            )
    by_policy: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for g in doc["training_level_mae"]:
        fe = cell.get((g["policy"], g["trajectory"], g["payload_g"]))
        if fe is not None:
            by_policy.setdefault((g["policy"], g["trajectory"]), []).append((g["train_mae_mm"], fe - g["train_mae_mm"]))
    for name in dict.fromkeys(n for n, _ in by_policy):
        if name.startswith("rrl_ff"):
            mine = [gap for (n, _), pairs in by_policy.items() if n == name for _, gap in pairs]
            verdicts.append(
                f"- {name}: sim-to-sim gap in time (FE in time − training level, same targets) ≤ {TARGET_GAP_MM:g} "
                f"mm: {'met' if max(abs(x) for x in mine) <= TARGET_GAP_MM else 'MISSED'} ({min(mine):+.2f} to "
                f"{max(mine):+.2f} mm)."
            )
    lines += ["Targets:", "", *verdicts, ""]
    if by_policy:
        lines += [
            "The sim-to-sim gap in time, per policy: MAE on its own training level (the dynamic reduced model, same "
            "moving targets) and the FE in time minus it [mm], over 0–300 g:",
            "",
            "| policy | trajectory | on the training level | gap |",
            "|---|---|---|---|",
        ]
        for (name, traj), pairs in by_policy.items():
            own, gap = [a for a, _ in pairs], [b for _, b in pairs]
            lines.append(f"| {name} | {traj} | {_span(own)} | {min(gap):+.2f} to {max(gap):+.2f} |")
        lines.append("")
    if doc["efficiency"]:
        lines += ["Training efficiency on the FE in time (held-out fixed targets, bisection over checkpoints):", ""]
        lines += [
            "| policy | observation | budget [env steps] | wall [s] | to 5 mm | to 2 mm |",
            "|---|---|---|---|---|---|",
        ]

        def steps(interval: list[int] | None) -> str:
            if interval is None:
                return "not within its budget"
            if interval[0] == interval[1]:  # already at or below at the first checkpoint: the prior's doing
                return f"≤ {interval[1]:,} (its first checkpoint)"
            return f"{interval[0]:,}–{interval[1]:,}"

        for e in doc["efficiency"]:
            lines.append(
                f"| {e['policy']} | {e['observation']} | {e['budget_env_steps']:,} | {e['wall_s']:.0f} | "
                f"{steps(e['steps_to_5mm'])} | {steps(e['steps_to_2mm'])} |"
            )
        lines += [
            "",
            "Wall: each run's training time, with two jobs sharing the machine's two cores (not a benchmark).",
            "",
        ]
    return [*lines, END]


def readme(doc: dict[str, Any]) -> list[str]:
    """The README's compact block: each learned controller's MAE range over the payloads on both moving targets (the
    model-based ones are in the README's block of the control study, on the same arm and targets)."""
    moving = _rows(doc, task="moving", plant="fem_time", effects="all", payload_told=True)
    controllers = list(dict.fromkeys(r["controller"] for r in moving if r["controller"].startswith(("rrl", "rl"))))
    trajectories = list(dict.fromkeys(r["trajectory"] for r in moving))
    lines = [README_BEGIN, "", "| controller | " + " | ".join(f"moving {t}, 10 Hz" for t in trajectories) + " |"]
    lines.append("|" + "---|" * (len(trajectories) + 1))
    for c in controllers:
        spans = [
            _span([r["mae_mm"] for r in moving if (r["controller"], r["trajectory"]) == (c, t)]) for t in trajectories
        ]
        lines.append(f"| {c} | " + " | ".join(spans) + " |")
    judged = [line for line in page(doc) if line.startswith("- ") and ("met" in line or "MISSED" in line)]
    met = sum(": met" in line for line in judged)
    lines += [
        "",
        f"MAE [mm] on the FE in time over 0–300 g, from `docs/residual_in_time.json`. Targets: {met} met, "
        f"{len(judged) - met} missed.",
        "",
        README_END,
    ]
    return lines


def splice(text: str, begin: str, end: str, block: list[str]) -> str:
    """`text` with the lines from `begin` to `end` replaced by `block` (which holds both markers)."""
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + "\n".join(block) + tail


def write_page(doc: dict[str, Any], path: Path, readme_path: Path | None = None) -> None:
    """Replace the generated block of `path` by `page(doc)`, and of `readme_path` by `readme(doc)`."""
    path.write_text(splice(path.read_text(), BEGIN, END, page(doc)))
    if readme_path is not None:
        readme_path.write_text(splice(readme_path.read_text(), README_BEGIN, README_END, readme(doc)))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--calibration", help="the calibration folder (reduced/, reduced_time/)")
    p.add_argument(
        "--evaluation",
        action="append",
        default=[],
        help="softarm evaluate --time --json of the controllers and policies; FILE=SUFFIX tags its policies (repeat)",
    )
    p.add_argument("--policy", action="append", default=[], help="a policy directory for the gap (repeat)")
    p.add_argument("--efficiency", action="append", default=[], help="a run for the steps to 5 and 2 mm (repeat)")
    p.add_argument("--out", default="docs/residual_in_time.json", help="the study's JSON")
    p.add_argument("--reuse", default=None, help="take the gaps and the crossings from this earlier --out")
    p.add_argument("--page", default=None, help="only write the generated block of this page from --out")
    p.add_argument("--readme", default=None, help="with --page: also the README's block")
    args = p.parse_args(argv)
    if args.page is not None:
        readme_path = None if args.readme is None else Path(args.readme)
        write_page(json.loads(Path(args.out).read_text()), Path(args.page), readme_path)
        return 0
    doc = study(args)
    Path(args.out).write_text(json.dumps(doc, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
