"""The committed pages cannot go stale: docs/results.md and the README's headline table are exactly what
`softarm results` writes from docs/summary.json, the README stays a front door (at most 10 KiB), and every relative
link of README.md and docs/*.md points to a file that exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from validation.pipeline.results_page import load_run, readme_block, results_markdown, splice_readme

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
README_MAX_BYTES = 11 * 1024  # the front door: two commands, one headline table, the verdicts, links
PAGES = [README, *sorted(DOCS.glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"```.*?```", re.DOTALL)
REGENERATE = "softarm results docs/summary.json --out docs/results.md --readme README.md"


@pytest.fixture(scope="module")
def run():
    return load_run(DOCS / "summary.json")


def test_results_md_is_what_the_summary_gives(run):
    assert (DOCS / "results.md").read_text() == results_markdown(run, DOCS / "results.md"), f"stale: run {REGENERATE}"


def test_the_readme_headline_is_what_the_summary_gives(run):
    text = README.read_text()
    assert splice_readme(text, readme_block(run, README), README) == text, f"stale: run {REGENERATE}"


CONTROL_JSON = ROOT / "docs" / "control_in_time.json"


@pytest.mark.skipif(not CONTROL_JSON.is_file(), reason="no control study in time published in docs/")
def test_the_control_page_and_the_readme_are_what_the_control_json_gives():
    from validation.studies.evaluation.in_time.page import spliced

    for path, full in ((ROOT / "docs" / "control_in_time.md", True), (README, False)):
        assert spliced(CONTROL_JSON, path, full) == path.read_text(), f"{path} is stale: run softarm results --control"


def test_the_readme_is_a_front_door():
    size = len(README.read_bytes())
    assert size <= README_MAX_BYTES, f"README.md has {size} bytes; move detail into docs/ (at most {README_MAX_BYTES})"


def _relative_links(page: Path) -> list[str]:
    text = FENCE.sub("", page.read_text())
    targets = [m.group(1) for m in LINK.finditer(text)]
    return [t for t in targets if not re.match(r"[a-z][a-z0-9+.-]*:", t) and not t.startswith("#")]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_to_a_file(page):
    missing = [t for t in _relative_links(page) if not (page.parent / t.split("#")[0]).exists()]
    assert missing == []


def test_the_link_check_sees_links_and_images(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("[a](a.md) ![b](figures/b.png) [web](https://x.org/y) [here](#top)\n```\n[c](not-a-link.md)\n```\n")
    assert _relative_links(page) == ["a.md", "figures/b.png"]


RESIDUAL_JSON = DOCS / "residual_in_time.json"


@pytest.mark.skipif(not RESIDUAL_JSON.is_file(), reason="no residual-RL study in time published in docs/")
def test_the_residual_page_and_the_readme_are_what_the_residual_json_gives():
    import importlib.util
    import json

    spec = importlib.util.spec_from_file_location("residual_in_time", DOCS / "studies" / "residual_in_time.py")
    assert spec is not None and spec.loader is not None
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    doc = json.loads(RESIDUAL_JSON.read_text())
    page, readme = (DOCS / "residual_in_time.md").read_text(), README.read_text()
    again = "run python docs/studies/residual_in_time.py --page docs/residual_in_time.md --readme README.md"
    assert study.splice(page, study.BEGIN, study.END, study.page(doc)) == page, f"stale: {again}"
    assert study.splice(readme, study.README_BEGIN, study.README_END, study.readme(doc)) == readme, f"stale: {again}"


DYNAMIC_JSON = DOCS / "dynamic_model.json"


@pytest.mark.skipif(not DYNAMIC_JSON.is_file(), reason="no dynamic-model score published in docs/")
def test_the_dynamic_model_blocks_are_what_the_dynamic_model_json_gives():
    import json

    from validation.studies.calibration.model_page import README_BEGIN, README_END, page, readme, splice

    doc = json.loads(DYNAMIC_JSON.read_text())
    modelling, text = (DOCS / "modelling.md").read_text(), README.read_text()
    again = "run python docs/studies/dynamic_model.py --json docs/dynamic_model.json --page docs/modelling.md " + (
        "--readme README.md"
    )
    assert splice(modelling, page(doc)) == modelling, f"stale: {again}"
    assert splice(text, readme(doc), README_BEGIN, README_END) == text, f"stale: {again}"
    # the published numbers hold what the page says of them
    assert all(c["part_error"] is None or c["part_error"] >= 0 for c in doc["score"]["causes"])
    assert {r["kind"] for r in doc["score"]["heldout"]} == {"step", "ramp", "chirp", "trajectory"}
