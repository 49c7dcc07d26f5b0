"""The dynamic profiler on hand-worked numbers."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from onboard.core.observations import (
    BandwidthEstimator,
    DecisionWindow,
    InterfaceThroughput,
    complexity_from_probe,
)

S = 1_000_000_000


def test_bandwidth_from_a_transfer_excludes_edge_time() -> None:
    b = BandwidthEstimator()
    # 50 kB in a 0.5 s round trip of which the edge took 0.1 s: 0.4 Mbit / 0.4 s
    assert b.on_transfer(50_000, 0.5, 0.1, t_ns=1 * S) == pytest.approx(1.0)
    assert b.value(1 * S) == pytest.approx(1.0)


def test_harmonic_smoothing_follows_drops_faster_than_rises() -> None:
    down, up = BandwidthEstimator(weight=0.5), BandwidthEstimator(weight=0.5)
    down.on_transfer(125_000, 1.0, 0.0, 0)  # 1 Mbit/s
    up.on_transfer(125_000, 1.0, 0.0, 0)
    down.on_transfer(125_000, 2.0, 0.0, 1)  # 0.5 Mbit/s
    up.on_transfer(125_000, 0.5, 0.0, 1)  # 2 Mbit/s
    assert down.value(1) == pytest.approx(2 / 3)  # harmonic mean of 1 and 0.5
    assert up.value(1) == pytest.approx(4 / 3)
    assert 1 - down.value(1) == pytest.approx(1 / 3)
    assert up.value(1) - 1 == pytest.approx(1 / 3)  # equal steps in 1/b


def test_estimate_goes_stale_and_a_lost_transfer_caps_it() -> None:
    b = BandwidthEstimator(max_age_s=10)
    assert math.isnan(b.value(0))
    b.on_transfer(125_000, 0.1, 0.0, 0)  # 10 Mbit/s
    assert b.value(5 * S) == pytest.approx(10)
    assert math.isnan(b.value(11 * S))
    b.on_failure(125_000, 2.0, 12 * S)  # not through in 2 s: below 0.5 Mbit/s
    assert b.value(12 * S) == pytest.approx(0.5)
    assert math.isnan(b.on_transfer(0, 1.0, 0.0, 13 * S))  # nothing to learn


@given(st.lists(st.tuples(st.integers(1_000, 10**6), st.floats(0.01, 10)), min_size=1, max_size=30))
def test_estimate_stays_within_the_samples(transfers: list[tuple[int, float]]) -> None:
    b = BandwidthEstimator()
    samples = [b.on_transfer(n, rtt, 0.0, i) for i, (n, rtt) in enumerate(transfers)]
    assert min(samples) - 1e-9 <= b.value(len(transfers)) <= max(samples) + 1e-9


def test_interface_throughput() -> None:
    it = InterfaceThroughput()
    assert all(math.isnan(x) for x in it.update(1000, 0, 0))
    tx, rx = it.update(1000 + 125_000, 250_000, S)
    assert (tx, rx) == (pytest.approx(1.0), pytest.approx(2.0))


def test_window_dynamics_and_complexity() -> None:
    w = DecisionWindow()
    assert math.isnan(w.close())
    w.add(0.0, 0.0)
    w.add(0.2, 1.0)
    w.add(math.nan, 0.5)  # a failed decision does not count
    assert w.close() == pytest.approx(0.1 + 0.09 * 0.5)
    assert math.isnan(w.close())  # a new window starts empty
    assert complexity_from_probe((0.4, 0.9), (0.1, 0.5)) == pytest.approx(0.42)
