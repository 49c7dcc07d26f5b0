"""experiments/scripts/error_correlation.py: a model's steering error along flights, fitted as the
imperfect perceiver's bias, spread and correlation length."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sim.flight.virtual_flight import run_virtual_flight
from tests.script_module import load_script
from tests.sim.test_geometric_pilot import _NoModel, _straight_flight


def _ou(n: int, step_m: float, length_m: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = math.exp(-step_m / length_m)
    e = np.empty(n)
    e[0] = rng.standard_normal()
    for i in range(1, n):
        e[i] = a * e[i - 1] + math.sqrt(1 - a * a) * rng.standard_normal()
    return e


@pytest.mark.parametrize("length_m", [1.5, 6.0, 20.0])
def test_the_correlation_length_of_a_known_process_is_found(length_m: float) -> None:
    script = load_script("error_correlation")
    s = np.arange(4000) * 0.25
    flights = [(s, 0.1 * _ou(len(s), 0.25, length_m, seed)) for seed in range(6)]
    rows = script.autocorrelation(flights)
    assert rows[0]["rho"] > rows[-1]["rho"]  # it decays
    got = script.correlation_length_m(rows)
    assert 0.7 * length_m < got < 1.4 * length_m


def test_the_gain_is_the_slope_within_each_flight() -> None:
    script = load_script("error_correlation")
    rng = np.random.default_rng(1)
    flights = []
    for bias in (-0.1, 0.05, 0.2):  # a bias per flight must not bend the slope
        x = rng.uniform(-0.6, 0.6, 300)
        flights.append((x, 0.6 * x + bias + 0.02 * rng.standard_normal(300)))
    assert script.fit_gain(flights) == pytest.approx(0.6, abs=0.01)
    # weak centring on straights (0.2 of small labels) must not set the bends' gain
    x = np.concatenate([rng.uniform(-0.1, 0.1, 3000), rng.uniform(0.3, 0.6, 300)])
    y = np.where(np.abs(x) < 0.2, 0.2 * x, 0.6 * x)
    assert script.fit_gain([(x, y)], min_label_rad=0.2) == pytest.approx(0.6, abs=1e-9)
    assert script.fit_gain([(x, y)]) < 0.6


def test_white_noise_has_no_length() -> None:
    script = load_script("error_correlation")
    rng = np.random.default_rng(0)
    s = np.arange(2000) * 0.25
    rows = script.autocorrelation([(s, rng.standard_normal(len(s)))])
    assert script.correlation_length_m(rows) == 0.0


def _fit(
    tmp: Path, pilot: str, capsys: pytest.CaptureFixture[str], route: str | None = None
) -> dict[str, Any]:
    """Two virtual flights of the geometric pilot with a known error, fitted back."""
    script = load_script("error_correlation")
    study = tmp / pilot.replace(":", "_").replace(",", "_")
    (study / "logs").mkdir(parents=True)
    for seed in (1, 2):
        spec = _straight_flight(tmp, pilot, forced_latency_s=0.1, seed=seed)
        spec = dataclasses.replace(spec, log=study / "logs" / f"{seed}.mcap")
        if route:
            spec = dataclasses.replace(spec, route=route)
        assert run_virtual_flight(spec, _NoModel()).decisions > 100  # type: ignore[arg-type]
    assert script.main([str(study), "--json"]) == 0
    summary: dict[str, Any] = json.loads(capsys.readouterr().out)["summary"]
    assert summary["flights"] == 2
    return summary


def test_it_recovers_the_perceiver_a_flight_was_flown_with(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    white = _fit(tmp_path, "label:bias=0.04,noise=0.05", capsys)
    assert white["bias_rad_mean"] == pytest.approx(0.04, abs=0.01)
    assert white["spread_rad"] == pytest.approx(0.05, abs=0.01)
    assert white["correlation_length_m"] < 0.3
    # Correlated noise and an under-steer on campus (on a straight road the label varies
    # only with the offsets the noise itself causes, so no gain can be told from it).
    corr = _fit(tmp_path, "label:0.7,noise=0.05,corr=1", capsys, route="campus")
    assert corr["gain"] == pytest.approx(0.7, abs=0.1)
    assert corr["pilot"].startswith("label:0.7")
    assert 0.4 < corr["correlation_length_m"] < 3.0
    script = load_script("error_correlation")
    assert script.main([str(tmp_path / "nothing")]) == 2
    assert "no such flight log or study folder" in capsys.readouterr().err
