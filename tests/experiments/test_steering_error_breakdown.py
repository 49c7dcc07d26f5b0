"""experiments/scripts/steering_error_breakdown.py: a weight set's steering error on frames of its
training routes and of unseen ones, by bins."""

from __future__ import annotations

import json

import numpy as np
import pytest

from a3d.nav.artifacts import default_weights_dir
from tests.script_module import load_script


def test_bins_split_the_squared_error_and_sign_it_towards_the_label() -> None:
    breakdown = load_script("steering_error_breakdown").breakdown
    label = np.array([0.05, -0.05, 0.5, -0.5])
    pred = np.array([0.05, -0.15, 0.3, -0.3])  # an under-steer of 0.2 in both bends
    rows = breakdown(pred, label, np.abs(label), (0.0, 0.1, 1.0))
    assert [r["n"] for r in rows] == [2, 2]
    assert sum(r["share_of_squared_error"] for r in rows) == pytest.approx(1.0, abs=1e-3)
    assert rows[1]["rmse_rad"] == pytest.approx(0.2)
    assert rows[1]["mean_error_towards_label_rad"] == pytest.approx(-0.2)  # under-steer
    assert rows[0]["mean_error_towards_label_rad"] == pytest.approx(0.05)  # away from 0


def test_a_small_run_reports_both_route_sets(capsys: pytest.CaptureFixture[str]) -> None:
    script = load_script("steering_error_breakdown")
    assert script.main([str(default_weights_dir()), "--frames", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for name in ("training_routes", "validation_routes"):
        assert set(out[name]) == {"448", "224", "112"}
        assert sum(b["n"] for b in out[name]["448"]["by_abs_label_rad"]) == 6
