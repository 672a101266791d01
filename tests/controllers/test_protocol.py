"""Tests for the helpers of `controllers.protocol`: the preview window, the target `lead` ahead and the range check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.protocol import check_range, lead_target, preview_needed, preview_window
from softarm_fem.errors import SoftarmInputError

T = 0.1  # [s]
TARGETS = np.arange(15, dtype=float).reshape(5, 3)  # (5, 3) [m]: distinct rows, linear in the row index


def test_preview_window_repeats_the_last_row_past_the_end():
    np.testing.assert_array_equal(preview_window(TARGETS, 1, 2), TARGETS[1:4])
    window = preview_window(TARGETS, 3, 4)
    assert window.shape == (5, 3)
    np.testing.assert_array_equal(window[:2], TARGETS[3:5])
    np.testing.assert_array_equal(window[2:], np.repeat(TARGETS[-1:], 3, axis=0))
    np.testing.assert_array_equal(preview_window(TARGETS, 4, 0), TARGETS[-1:])


@pytest.mark.parametrize("lead", [0.0, 0.03, 0.1, 0.12, 0.25])
def test_lead_target_is_linear_between_the_preview_instants(lead):
    # rows linear in time, r(t_k + s) = r_k + (s / T) (r_(k+1) - r_k): the interpolation is exact
    preview = TARGETS[:4]
    expected = TARGETS[0] + (lead / T) * (TARGETS[1] - TARGETS[0])
    np.testing.assert_allclose(lead_target(preview, T, lead), expected, rtol=0, atol=1e-12)


def test_lead_target_weights_the_two_neighbouring_rows():
    # a reference that is not linear: the value at 1.25 T is 3/4 of row 1 plus 1/4 of row 2
    preview = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]])
    np.testing.assert_allclose(lead_target(preview, T, 0.125), [1.0, 0.5, 0.0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("lead", [0.0, 0.05, 0.12, 1.5])
def test_a_one_row_preview_gives_the_current_target_whatever_the_lead(lead):
    np.testing.assert_array_equal(lead_target(TARGETS[2:3], T, lead), TARGETS[2])


def test_beyond_the_preview_the_last_row():
    preview = TARGETS[:3]  # covers 2 T
    for lead in (0.2, 0.21, 0.5, 2.0):
        np.testing.assert_array_equal(lead_target(preview, T, lead), TARGETS[2])


def test_preview_needed_covers_the_lead():
    assert preview_needed(T, 0.0) == 0
    assert preview_needed(T, 0.12) == 2
    assert preview_needed(T, 0.1) == 1  # exactly one period: no extra instant from round-off
    assert preview_needed(T, 0.3) == 3


def test_check_range_accepts_and_returns_a_float():
    assert check_range("lead", 1, "s", 0.0, 2.0) == 1.0
    assert isinstance(check_range("lead", np.float64(0.5), "s", 0.0, 2.0), float)
    assert check_range("lead", 2.0, "s", 0.0, 2.0) == 2.0  # the range is closed


@pytest.mark.parametrize("value", [math.nan, math.inf, -0.1, 2.5])
def test_check_range_refuses_naming_value_and_unit(value):
    with pytest.raises(SoftarmInputError) as info:
        check_range("feedforward lead", value, "s", 0.0, 2.0)
    message = str(info.value)
    assert "feedforward lead" in message and repr(value) in message and " s " in message and "[0, 2]" in message
