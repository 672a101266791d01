"""The control study's page: its verdicts say met or MISSED from the rows' own numbers, the summary table spans the
payloads, and a page without markers is refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from softarm_fem.errors import SoftarmInputError
from validation.studies.evaluation.in_time.page import PAGE_BEGIN, PAGE_END, page_block, splice, summary_table, verdicts


def _row(controller, task, plant, traj, g, mae, told=True, hz=10.0):
    effects = "none" if plant == "fem_static" else "all"
    return {
        "task": task, "trajectory": traj, "payload_g": g, "controller": controller, "plant": plant, "control_hz": hz,
        "mae_mm": mae, "final_mm": mae, "effects": effects, "payload_told": told,
    }  # fmt: skip


def _data(mpc_circle_300: float) -> dict:
    rows = []
    for g in (0.0, 300.0):
        rows += [_row("mpc", "moving", "fem_time", t, g, 1.0) for t in ("circle", "viviani")]
        rows += [_row("ff_integral", "moving", "fem_time", t, g, 2.0) for t in ("circle", "viviani")]
        rows += [
            _row(c, "points", p, "circle", g, 0.05) for c in ("mpc", "ff_integral") for p in ("fem_static", "fem_time")
        ]
        rows += [_row("mpc", "moving", "fem_time", "circle", g, 1.2, told=False)]
    for r in rows:
        if (r["controller"], r["trajectory"], r["payload_g"], r["task"], r["payload_told"]) == (
            "mpc",
            "circle",
            300.0,
            "moving",
            True,
        ):
            r["mae_mm"] = mpc_circle_300
    return {"rows": rows, "effects_budget": [], "convergence": [], "failures": [], "simulated_s": 0.0,
            "episode_wall_s": {}, "episode_cpu_s": {}, "spec_hash": "x"}  # fmt: skip


def test_a_target_is_met_or_missed_by_its_worst_payload():
    met = verdicts(_data(1.4))
    assert "- mpc, moving circle, FE in time, 10 Hz, every payload: ≤ 1.5 mm: met (worst 1.40 mm)" in met
    missed = verdicts(_data(1.6))
    assert "- mpc, moving circle, FE in time, 10 Hz, every payload: ≤ 1.5 mm: MISSED (worst 1.60 mm)" in missed
    # ff_integral's Viviani target is 1.5 mm: 2.0 misses it, its circle target (3 mm) is met
    assert any(v.startswith("- ff_integral, moving viviani") and "MISSED (worst 2.00 mm)" in v for v in met)
    assert any(v.startswith("- ff_integral, moving circle") and "met (worst 2.00 mm)" in v for v in met)
    # the payload not told: 1.2 / 1.0 = 1.2 <= 1.5 (the 300 g told row of 1.6 makes it 0.75 there)
    assert any("payload not told" in v and "met (worst ratio 1.20)" in v for v in missed)


def test_the_summary_spans_the_payloads():
    table = "\n".join(summary_table(_data(1.6)))
    assert "| mpc | 1.00–1.60 | 1.00 | 0.05 | 0.05 |" in table


def test_a_page_without_markers_is_refused(tmp_path):
    with pytest.raises(SoftarmInputError, match="no control-in-time markers"):
        splice("no markers here", "x", Path("page.md"))
    block = page_block(_data(1.0), "x.json", full=False)
    assert block.startswith(PAGE_BEGIN) and block.endswith(PAGE_END)
    assert splice(f"a\n{PAGE_BEGIN}\nold\n{PAGE_END}\nb", block, Path("p.md")) == f"a\n{block}\nb"
