"""`validation.plots`: the backend is left alone wherever one is usable."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _backend_after(code: str, **env: str) -> str:
    """The backend name printed by `code` (which ends by printing it) in a fresh interpreter."""
    environ = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run(
        [sys.executable, "-c", code], env={**environ, **env}, capture_output=True, text=True, check=True
    )
    return result.stdout.strip().splitlines()[-1].lower()


def test_an_imported_pyplot_keeps_its_backend():
    code = (
        "import matplotlib; matplotlib.use('svg'); import matplotlib.pyplot\n"
        "from validation.plots import pyplot\n"
        "print(pyplot().get_backend())"
    )
    assert _backend_after(code, DISPLAY=":0") == "svg"


def test_an_explicit_backend_choice_is_respected():
    code = "from validation.plots import pyplot\nprint(pyplot().get_backend())"
    assert _backend_after(code, MPLBACKEND="svg") == "svg"


@pytest.mark.skipif(sys.platform.startswith(("darwin", "win")), reason="native backends need no display there")
def test_headless_without_a_display():
    code = "from validation.plots import pyplot\nprint(pyplot().get_backend())"
    assert _backend_after(code) == "agg"
