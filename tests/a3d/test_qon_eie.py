"""QoN (Eq. 2) and EIE (Eqs. 3-4) on hand-worked numbers and edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from a3d.eie import complexity, dynamics
from a3d.errors import InputError
from a3d.qon import qon, windowed_qon


def test_qon_hand_worked() -> None:
    # errors 0.05, 0.13 (on the threshold: a success), 0.2, 0.5 -> 2 of 4
    pred = [0.10, 0.33, -0.2, 1.0]
    truth = [0.05, 0.20, 0.0, 0.5]
    assert qon(pred, truth, 0.13) == pytest.approx(0.5)


def test_qon_empty_window_is_zero() -> None:
    assert qon([], []) == 0.0


def test_qon_nan_is_a_clear_error() -> None:
    with pytest.raises(InputError, match=r"predicted_rad\[1\] is nan"):
        qon([0.0, math.nan], [0.0, 0.0])


def test_qon_length_mismatch() -> None:
    with pytest.raises(InputError, match="one ground truth per decision"):
        qon([0.0], [0.0, 0.1])


def test_windowed_qon() -> None:
    t = [0.5, 1.0, 4.9, 5.0, 7.0, 12.0]
    pred = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    truth = [0.0] * 6
    out = windowed_qon(t, pred, truth, start_s=0.0, end_s=15.0, window_s=5.0)
    # window 0: 2 of 3, window 1: 2 of 2, window 2: 1 of 1
    np.testing.assert_allclose(out, [2 / 3, 1.0, 1.0])


@given(st.lists(st.floats(-3, 3), min_size=1, max_size=50), st.floats(0, 1))
def test_qon_is_a_fraction_and_exact_predictions_score_one(xs: list[float], eps: float) -> None:
    assert qon(xs, xs, eps) == 1.0
    shifted = [x + eps + 0.01 for x in xs]
    assert qon(shifted, xs, eps) == 0.0


def test_complexity_hand_worked() -> None:
    # |0.4 - 0.1| + 0.3 * |0.9 - 0.5| = 0.3 + 0.12
    assert complexity(0.4, 0.1, 0.9, 0.5) == pytest.approx(0.42)


def test_dynamics_hand_worked() -> None:
    # theta = [0, 0.2] -> std 0.1; p = [0, 1] -> std 0.5; d = 0.1 + 0.09 * 0.5
    assert dynamics([0.0, 0.2], [0.0, 1.0]) == pytest.approx(0.145)
    assert dynamics([0.3], [0.7]) == 0.0


def test_eie_edge_cases() -> None:
    assert math.isnan(dynamics([], []))
    with pytest.raises(InputError, match="NaN"):
        dynamics([0.0, math.nan], [0.0, 0.0])
    with pytest.raises(InputError, match="collision_low is nan"):
        complexity(0.0, 0.0, 0.0, math.nan)
    with pytest.raises(InputError):
        dynamics([0.0], [0.0, 1.0])
