"""A lower bound for linear modal models of the arm in time, and the frequency accuracy that 1 mm asks for.

A development measurement behind the "where the error comes from" paragraphs of docs/modelling.md, on the default
arm's held-out calibration transients (`ReducedTimeFitConfig().holdout`: steps and ramps at 0-300 g, 5 s each, at
the arm's control rate), every one driven open loop from rest on the FE in time:

1. **The linear bound.** About each transient's end pose, the FE's own lowest modes (undamped frequency and damping
   ratio from its damped eigen-analysis) give the tip as the quasi-static tip plus a sum of modal responses,

       tip(t) = x_s(P_e(t)) + sum_j c_j s_j(t),   s_j'' + 2 zeta_j w_j s_j' + w_j^2 s_j = -(w'' + 2 zeta_j w_j w')

   with w(t) the effective pressures' progress along their path (a second input for the part of the path off the
   straight line, where the valves' rate limit bends it) and c_j (3,) the mode's tip residue. The residues (and,
   in the "+ rate" forms, a second set on s_j') are fitted **per transient** by least squares on that transient's
   own FE tips: no linear model with these modes at the end pose can do better on it. x_s is the calibrated static
   reduced model at the effective pressures (the torch ports of the valve and creep models, on a 1 ms grid).
2. **The phase budget.** The FE's own free swing after the input settles (`scoring.swing_fit` from 1 s on: amplitude
   A, frequency, damping) and the tip error that a relative frequency error delta alone would add to it over the
   transient, 2 A exp(-sigma t) |sin(delta w_d t / 2)|, as an MAE over the transient's duration; and the same fit
   against the FE's eigen-analysis at the end pose, by the first pair's split there (one damped sine is the free
   swing only where the pair is not split: a split pair beats, which one sine reads as extra or missing damping).

    softarm calibrate --out DIR                                    # the static reduced model (DIR/reduced)
    python docs/studies/linear_modal_bound.py --reduced DIR/reduced --out docs/linear_modal_bound.json \
        --page docs/modelling.md

Prints the tables in markdown and, with ``--page``, writes them into that page's generated block; ``--json FILE``
instead of ``--reduced`` rewrites the block from a published JSON. `--workers` sets the FE pool (default: one per
core).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

BEGIN = "<!-- BEGIN GENERATED: linear modal bound (docs/studies/linear_modal_bound.py --page, from its JSON) -->"
END = "<!-- END GENERATED: linear modal bound -->"
FORMS = (  # name, modes used (lowest first), with the rate term's residues, with the off-line input
    ("quasi-static (no modes)", 0, False, False),
    ("first bending pair", 2, False, False),
    ("first and second pair", 4, False, False),
    ("first pair, + rate residues", 2, True, False),
    ("first and second pair, + rate residues", 4, True, False),
    ("first pair, + rate residues, + off-line input", 2, True, True),
)
DELTAS_PCT = (0.05, 0.1, 0.25, 0.5, 1.0, 1.5)  # [%] relative frequency errors of the phase budget
FINE = 100  # sub-intervals per control period of the effective-pressure grid
# [%] the first pair's split at the end pose (higher / lower frequency - 1), as tabulated: one damped sine is the
# free swing only where the pair is not split; a split pair beats, which a single sine reads as damping
SPLIT_CLASSES_PCT = ((0.0, 1.0), (1.0, 5.0), (5.0, math.inf))
SWING_FROM_S = 1.0  # [s] the free swing's fit starts here (the input has settled)


def effective_pressures(spec: Any, starts: np.ndarray, commands: np.ndarray, period: float) -> np.ndarray:
    """Effective pressures (N * FINE + 1, B, 6) [Pa] on the fine grid (the torch ports of the valve and creep)."""
    import torch

    from fidelity_levels.reduced_time.inputs import TorchActuation, TorchCreep

    act, creep = TorchActuation(spec.actuation), TorchCreep(spec.material, enabled=True)
    p0 = torch.as_tensor(starts)
    act.reset(p0)
    creep.reset(p0)
    out, t0 = [starts], 0.0
    for k in range(commands.shape[1]):
        times = [t0 + period * (i + 1) / FINE for i in range(FINE)]
        times[-1] = (k + 1) * period
        act.command(t0, torch.as_tensor(commands[:, k]))
        out.extend(creep.advance(times, act.advance(times)).numpy())
        t0 = times[-1]
    return np.asarray(out)


def inputs(pe: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(progress along start -> end (K, B), progress off the line along its main direction (K, B), the largest
    distance off the line relative to the path's length (B,))."""
    delta = pe[-1] - pe[0]
    w = np.einsum("tbi,bi->tb", pe - pe[0], delta) / (delta * delta).sum(1)
    off = pe - pe[0] - w[..., None] * delta
    w2 = np.zeros_like(w)
    for b in range(pe.shape[1]):
        if np.abs(off[:, b]).max() > 1e-6 * np.abs(delta[b]).max():
            w2[:, b] = off[:, b] @ np.linalg.svd(off[:, b], full_matrices=False)[2][0]
    return w, w2, np.linalg.norm(off, axis=-1).max(0) / np.linalg.norm(delta, axis=1)


def modal_response(w: np.ndarray, wn: float, zeta: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """s = xi - w and s' / wn at every FINE-th sample, xi'' + 2 zeta wn xi' + wn^2 xi = wn^2 w (w held over each h,
    the dynamic reduced model's exact underdamped propagator), from rest at w[0]."""
    import torch

    from fidelity_levels.reduced_time.modes import propagator

    f11, f12, f21, f22 = (float(f) for f in propagator(torch.tensor(wn), torch.tensor(zeta), h))
    x, v = w[0], 0.0
    pos, vel = [0.0], [0.0]
    for i in range(1, len(w)):
        z = x - w[i]
        x, v = w[i] + f11 * z + f12 * v, f21 * z + f22 * v
        if i % FINE == 0:
            pos.append(x - w[i])
            vel.append(v / wn)
    return np.asarray(pos), np.asarray(vel)


def linear_bound(
    err_qs: np.ndarray, w: np.ndarray, w2: np.ndarray, modes: list[tuple[np.ndarray, ...]], h: float
) -> dict[str, np.ndarray]:
    """Per form, the tip error (N + 1, B) [m] left after the per-transient least-squares residues."""
    out = {}
    for name, count, rate, off_line in FORMS:
        left = np.zeros(err_qs.shape[:2])
        for b in range(err_qs.shape[1]):
            _, fd, zeta, _ = modes[b]
            cols = []
            for j in range(count):
                wn = 2.0 * math.pi * fd[j] / math.sqrt(1.0 - zeta[j] ** 2)
                for profile in (w[:, b], w2[:, b]) if off_line else (w[:, b],):
                    pos, vel = modal_response(profile, wn, float(zeta[j]), h)
                    cols.extend((pos, vel) if rate else (pos,))
            y = err_qs[:, b]
            if cols:
                a = np.stack(cols, 1)
                y = y - a @ np.linalg.lstsq(a, y, rcond=None)[0]
            left[:, b] = np.linalg.norm(y, axis=-1)
        out[name] = left
    return out


def phase_budget(swings: list[Any], duration: float, period: float) -> dict[float, float]:
    """delta [%] -> the mean over transients of the MAE [m] that a relative frequency error delta alone adds to the
    FE's own free swing over the transient."""
    t = period * np.arange(int(round(duration / period)) + 1)
    out = {}
    for delta in DELTAS_PCT:
        maes = []
        for sw in swings:
            wd = 2.0 * math.pi * sw.frequency * math.sqrt(1.0 - sw.zeta**2)
            sigma = sw.zeta * 2.0 * math.pi * sw.frequency
            # the fitted amplitude is the swing's at SWING_FROM_S: back to t = 0 along its decay
            amp = sw.amplitude * math.exp(sigma * SWING_FROM_S)
            maes.append(float(np.mean(2.0 * amp * np.exp(-sigma * t) * np.abs(np.sin(0.5 * delta / 100 * wd * t)))))
        out[delta] = float(np.mean(maes))
    return out


def main(argv: list[str] | None = None) -> int:
    import torch

    from fidelity_levels.reduced import ReducedModel
    from fidelity_levels.reduced_time.config import ReducedTimeFitConfig
    from fidelity_levels.reduced_time.fit import TransientData
    from fidelity_levels.reduced_time.scoring import swing_fit
    from fidelity_levels.reduced_time.transients import design_transients, run_tasks, simulate_transient
    from fidelity_levels.sweep import make_executor
    from softarm_fem import default_arm
    from softarm_fem.fe_model import ArmFEModel
    from softarm_fem.provenance import sha256_file, write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reduced", type=Path, help="the static reduced artifact of the default arm")
    ap.add_argument("--json", type=Path, help="a published JSON to write the page from")
    ap.add_argument("--page", type=Path, help="the page whose generated block to rewrite (docs/modelling.md)")
    ap.add_argument("--out", type=Path, help="where to write the JSON (docs/linear_modal_bound.json)")
    ap.add_argument("--workers", type=int, default=None, help="FE processes (default: one per core)")
    args = ap.parse_args(argv)
    if args.json is not None:
        return publish(json.loads(args.json.read_text()), args.page)
    if args.reduced is None:
        ap.error("give --reduced or --json")
    torch.set_num_threads(1)
    t_start = time.perf_counter()
    spec = default_arm()
    static = ReducedModel.load(args.reduced, spec)
    period = spec.control.period
    design = ReducedTimeFitConfig().holdout
    held = design_transients(spec, design, period)
    with make_executor(None, args.workers) as ex:
        runs = run_tasks(ex, simulate_transient, [(spec, t) for t in held], print)
    data = TransientData.from_runs(held, runs)
    n = data.commands.shape[1]
    pe = effective_pressures(spec, data.starts, data.commands, period)
    assert data.effective is not None
    port_error = float(np.abs(pe[::FINE] - data.effective).max())  # the torch ports against the FE plant's own
    w, w2, off_line = inputs(pe)
    flat = torch.as_tensor(pe[::FINE].reshape(-1, 6))
    with torch.no_grad():
        xs = static.tip_position_torch(flat, torch.as_tensor(np.tile(data.payload, n + 1))).numpy()
    err_qs = data.tips - xs.reshape(n + 1, -1, 3)
    fe = ArmFEModel(spec)
    modes = [fe.modes(pe[-1, b], float(data.payload[b]), 4) for b in range(len(held))]
    left = linear_bound(err_qs, w, w2, modes, period / FINE)
    swings = [swing_fit(err_qs[:, b], period, SWING_FROM_S) for b in range(len(held))]
    budget = phase_budget(swings, design.duration, period)
    payloads = sorted({round(float(m), 9) for m in data.payload})
    t = period * np.arange(n + 1)
    windows = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, design.duration + period))
    doc = {
        "transients": [{"name": h.name, "kind": h.kind, "payload_g": 1e3 * h.payload} for h in held],
        "spec_hash": spec.spec_hash,
        "static_metadata_sha256": sha256_file(args.reduced / "metadata.json"),
        "duration_s": design.duration,
        "control_hz": 1.0 / period,
        "effective_port_error_pa": port_error,
        "path_off_line_max": [float(x) for x in off_line],
        "bound": [
            {
                "form": name,
                "mae_mm": {f"{1e3 * m:g}": 1e3 * float(e[:, np.isclose(data.payload, m)].mean()) for m in payloads},
                "max_mm": 1e3 * float(e.max()),
                "over_time_mm": [1e3 * float(e[(t >= a - 1e-9) & (t < b - 1e-9)].mean()) for a, b in windows],
            }
            for name, e in left.items()
        ],
        "windows_s": [list(x) for x in windows],
        "free_swing": [
            {
                "amplitude_mm": 1e3 * s.amplitude,
                "frequency_hz": s.frequency,
                "damping_ratio": s.zeta,
                # against the FE's eigen-analysis at the end pose (the first pair's mean)
                "frequency_vs_eigen_pct": 100.0 * (s.frequency / float(np.mean(m[0][:2])) - 1.0),
                "damping_vs_eigen_pct": 100.0 * (s.zeta / float(np.mean(m[2][:2])) - 1.0),
            }
            for s, m in zip(swings, modes, strict=True)
        ],
        "phase_budget": [{"delta_pct": d, "mae_mm": 1e3 * v} for d, v in budget.items()],
        "fe_modes": [
            {"undamped_hz": [float(x) for x in m[0]], "damping_ratio": [float(x) for x in m[2]]} for m in modes
        ],
        "wall_s": time.perf_counter() - t_start,
    }
    if args.out is not None:
        write_json(args.out, doc)
    return publish(json.loads(json.dumps(doc)), args.page)


def publish(doc: dict[str, Any], path: Path | None) -> int:
    """Print the tables; with `path`, write them into its generated block."""
    from validation.studies.calibration.model_page import splice

    print(page(doc))
    if path is not None:
        path.write_text(splice(path.read_text(), [BEGIN, "", page(doc), "", END], BEGIN, END))
    return 0


def page(doc: dict[str, Any]) -> str:
    """The two tables in markdown."""
    pays = list(doc["bound"][0]["mae_mm"])
    win = " | ".join(f"{a:g}-{min(b, doc['duration_s']):g} s" for a, b in doc["windows_s"])
    lines = [
        "| linear form about the end pose (residues fitted per transient) | "
        + " | ".join(f"MAE {p} g" for p in pays)
        + f" | max | {win} |",
        "|---|" + "---|" * (len(pays) + 1 + len(doc["windows_s"])),
    ]
    for row in doc["bound"]:
        cells = [f"{row['mae_mm'][p]:.2f}" for p in pays] + [f"{row['max_mm']:.1f}"]
        cells += [f"{x:.2f}" for x in row["over_time_mm"]]
        lines.append(f"| {row['form']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| frequency error alone [%] | " + " | ".join(f"{r['delta_pct']:g}" for r in doc["phase_budget"]) + " |",
    ]
    lines += ["|---|" + "---|" * len(doc["phase_budget"])]
    lines += [
        "| MAE it adds to the FE's free swing [mm] | "
        + " | ".join(f"{r['mae_mm']:.2f}" for r in doc["phase_budget"])
        + " |"
    ]
    lines += [
        "",
        "| first pair's split at the end pose | transients | free-swing amplitude [mm] | one damped sine from 1 s on "
        "against the FE's eigen-analysis: frequency, mean abs | damping ratio, mean abs |",
        "|---|---|---|---|---|",
    ]
    splits = [100.0 * (m["undamped_hz"][1] / m["undamped_hz"][0] - 1.0) for m in doc["fe_modes"]]
    for lo, hi in SPLIT_CLASSES_PCT:
        rows = [r for r, x in zip(doc["free_swing"], splits, strict=True) if lo <= x < hi]
        if rows:
            f = np.mean([abs(r["frequency_vs_eigen_pct"]) for r in rows])
            z = np.mean([abs(r["damping_vs_eigen_pct"]) for r in rows])
            amp = [r["amplitude_mm"] for r in rows]
            label = f"{lo:g}-{hi:g} %" if math.isfinite(hi) else f">= {lo:g} %"
            lines.append(f"| {label} | {len(rows)} | {min(amp):.0f}-{max(amp):.0f} | {f:.2f} % | {z:.0f} % |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
