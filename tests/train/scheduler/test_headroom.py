"""The learnability check: a state that predicts the winner shows up as cross-validated
gain, a state that does not shows none, and the in-sample figure brackets both."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import InputError
from a3d.scheduler.actions import N_ACTIONS
from a3d.scheduler.observation import OBS_DIM
from train.scheduler.headroom import FEATURES, headroom, quantile_bins
from train.scheduler.oracle_labels import WindowLabels

ROOT = Path(__file__).resolve().parents[3]
BW = FEATURES["bandwidth"]


def windows(n: int, seed: int, signal: float, noise: float = 0.05) -> WindowLabels:
    """Windows at 4 edge cores where action 2 wins by ``signal`` when the bandwidth
    feature is positive and action 0 wins by it otherwise, plus per-window noise."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    qon = 0.8 + noise * rng.normal(size=(n, N_ACTIONS))
    high = obs[:, BW] > 0
    qon[high, 2] += signal
    qon[~high, 0] += signal
    return WindowLabels(
        obs_eie=obs,
        obs_raw=obs.copy(),
        qon=qon.astype(np.float32),
        latency_s=np.full((n, N_ACTIONS), 0.2, np.float32),
        oracle=np.argmax(qon, axis=1),
        cores=np.full(n, 4.0, np.float32),
    )


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), signal=st.floats(0.0, 0.2))
def test_in_sample_gain_is_between_zero_and_the_oracles(seed: int, signal: float) -> None:
    h = headroom(windows(400, seed, signal), 4.0, ("bandwidth", "complexity"), repeats=3)
    assert -1e-9 <= h.in_sample_gain <= h.oracle_gain + 1e-9


def test_a_state_that_predicts_the_winner_shows_as_cross_validated_gain() -> None:
    # half the windows favour each action by 0.1: a bin policy on bandwidth gets
    # +0.1 on every window, the best fixed action on half of them: +0.05
    h = headroom(windows(4000, 1, 0.1), 4.0, ("bandwidth",), bins=2)
    assert h.cv_gain == pytest.approx(0.05, abs=0.01)
    assert h.cv_gain_sd < 0.01


def test_a_state_that_predicts_nothing_shows_no_cross_validated_gain() -> None:
    labels = windows(4000, 2, 0.1)
    # the same labels, binned on a feature unrelated to the winner
    h = headroom(labels, 4.0, ("link_age", "dynamics"), bins=4)
    assert h.in_sample_gain > 0.0  # it fits noise ...
    assert abs(h.cv_gain) < 0.01  # ... which does not carry over
    assert h.oracle_gain > 0.05


def test_rows_are_taken_near_the_asked_edge_cores() -> None:
    labels = windows(200, 3, 0.1)
    with pytest.raises(InputError, match="near 1 edge cores"):
        headroom(labels, 1.0, ("bandwidth",))
    with pytest.raises(InputError, match="unknown feature 'speed'"):
        headroom(labels, 4.0, ("speed",))


def test_quantile_bins_split_evenly_and_keep_ties_together() -> None:
    v = np.arange(100, dtype=np.float32)
    assert np.bincount(quantile_bins(v, 4)).tolist() == [25, 25, 25, 25]
    assert set(quantile_bins(np.zeros(10, np.float32), 4).tolist()) == {0}


def test_the_script_reads_saved_labels_and_names_a_bad_file(tmp_path: Path) -> None:
    path = tmp_path / "labels.npz"
    windows(400, 4, 0.1).save(str(path))
    script = str(ROOT / "experiments" / "scripts" / "causal_headroom.py")
    # every row of the script is at 1-8 cores: give it windows at all of them
    labels = WindowLabels.load(str(path))
    labels.cores[:] = np.repeat([1.0, 2.0, 4.0, 8.0], 100)
    labels.save(str(path))
    out = subprocess.run(
        [sys.executable, script, "--labels", str(path), "--features", "bandwidth", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    rows = json.loads(out.stdout)
    assert [r["edge_cores"] for r in rows] == [1.0, 2.0, 4.0, 8.0]
    assert all(r["rows"] == 100 for r in rows)
    bad = tmp_path / "bad.npz"
    bad.write_text("not numpy")
    res = subprocess.run(
        [sys.executable, script, "--labels", str(bad)], capture_output=True, text=True
    )
    assert res.returncode == 2
    assert "not a labelled-windows file" in res.stderr
