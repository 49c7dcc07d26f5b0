"""What a prediction table says about the model: worked out by hand on a made-up table."""

from __future__ import annotations

import numpy as np
import pytest

from a3d.scheduler.actions import ACTIONS, N_ACTIONS, Action
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.table_summary import action_agreement, summary_markdown, truth_persistence


def _table() -> PredictionTable:
    """Two 10 fps flights of 100 frames. Truth: 0 rad, then from frame 50 a ramp of
    0.02 rad a frame. 224/onboard is 0.2 rad off on every fourth frame, else exact."""
    n = 100
    k = np.arange(n)
    truth = np.where(k < 50, 0.0, 0.02 * (k - 50))
    steer = np.repeat(np.concatenate([truth, truth])[:, None], N_ACTIONS, axis=1)
    off = Action(224, False).index
    steer[::4, off] += 0.2
    jpeg = np.zeros((2 * n, N_ACTIONS))
    for a in ACTIONS:
        if a.offload:
            jpeg[:, a.index] = 1000 * a.resolution_px // 112
    return PredictionTable(
        fps=10.0,
        steering_rad=steer.astype(np.float16),
        collision_prob=np.zeros((2 * n, N_ACTIONS), dtype=np.float16),
        jpeg_bytes=jpeg.astype(np.uint32),
        flight_start=np.array([0, n, 2 * n]),
        flight_route=("a", "b"),
        flight_split=("train", "eval"),
        flight_speed_m_s=(3.0, 3.0),
    )


def test_each_action_against_the_truth_of_its_frame() -> None:
    rows = {r.action.label: r for r in action_agreement(_table(), epsilon_rad=0.13)}
    assert rows["448/edge-q95"].median_error_rad == 0.0
    assert rows["448/edge-q95"].within_epsilon == 1.0
    assert rows["224/onboard"].within_epsilon == pytest.approx(0.75)
    assert rows["224/onboard"].median_jpeg_bytes is None
    assert rows["448/edge-q60"].median_jpeg_bytes == 4000


def test_truth_persistence_counts_within_each_flight() -> None:
    # 0.7 s = 7 frames: a pair with both ends on the ramp differs by 0.14 rad, so of the
    # 93 pairs of a flight those that start at frames 0..49 are within epsilon; no pair
    # spans the two flights (the jump back to 0 rad would fail it)
    shares = truth_persistence(_table(), lags_s=(0.1, 0.7), epsilon_rad=0.13)
    assert shares[0.1] == 1.0
    assert shares[0.7] == pytest.approx(50 / 93)
    text = summary_markdown(_table(), epsilon_rad=0.13)
    assert "| 224/onboard | 0.000 | 0.750 | - |" in text and "0.7 s later on 53.8%" in text
