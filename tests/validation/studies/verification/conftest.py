"""Shared data of the verification tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def quick_case_names() -> tuple[str, ...]:
    """The cases of `softarm verify --quick`, in the order its report lists them (`quick_case_names.txt`)."""
    text = (Path(__file__).parent / "quick_case_names.txt").read_text()
    return tuple(line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#"))
