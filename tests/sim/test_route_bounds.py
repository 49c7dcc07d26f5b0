"""A route's bounds, checked before the world is built, and the road's self-clearance
check in time linear in the road's length (the same answer as comparing every pair)."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import ConfigError
from sim.world.route_io import MAX_ROUTE_LENGTH_M, first_close_pair, parse_route
from tests.hil.test_flight import ROUTE


def _brute(s: np.ndarray, ne: np.ndarray, within: float, apart: float) -> tuple[int, int] | None:
    d = np.hypot(ne[:, None, 0] - ne[None, :, 0], ne[:, None, 1] - ne[None, :, 1])
    bad = (d < within) & (np.abs(s[:, None] - s[None, :]) > apart)
    hits = np.argwhere(bad)
    return (int(hits[0][0]), int(hits[0][1])) if len(hits) else None


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=120),
    st.floats(0.5, 20.0),
    st.floats(0.0, 30.0),
)
def test_the_cell_search_finds_the_pair_every_pair_comparison_finds(
    points: list[tuple[float, float]], within: float, apart: float
) -> None:
    ne = np.array(points, dtype=np.float64)
    s = np.arange(len(points), dtype=np.float64)
    assert first_close_pair(s, ne, within, apart) == _brute(s, ne, within, apart)


def _route(segments: list[dict[str, Any]]) -> dict[str, Any]:
    return {**ROUTE, "centreline": segments}


def test_a_road_wound_into_one_spot_is_refused_quickly_and_in_little_memory() -> None:
    """Thousands of circles over one spot: every point has every other as a neighbour
    (n^2 candidate pairs), checked in chunks."""
    wound = _route([{"type": "arc", "radius_m": 5, "angle_deg": 359}] * 1500)
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="passes within"):
        parse_route(json.loads(json.dumps(wound)))
    assert time.monotonic() - t0 < 30


def test_the_longest_route_loads_in_seconds() -> None:
    n = 5
    longest = _route([{"type": "straight", "length_m": MAX_ROUTE_LENGTH_M / n}] * n)
    t0 = time.monotonic()
    assert parse_route(longest).length_m == pytest.approx(MAX_ROUTE_LENGTH_M)
    assert time.monotonic() - t0 < 30  # was ~60 s at 50 km with the pairwise check


@pytest.mark.parametrize(
    ("route", "says"),
    [
        (_route([{"type": "straight", "length_m": 3e4}] * 2), "60,000 m long"),
        (_route([{"type": "straight", "length_m": 1e12}]), "expected a number <= 50000"),
        (_route([{"type": "arc", "radius_m": 1e9, "angle_deg": 10}]), "radius_m"),
        (_route([{"type": "straight", "length_m": 1}] * 10_001), "at most 10,000 items"),
        ({**ROUTE, "obstacles": [{}] * 20_001}, "obstacles: at most 20,000 items"),
        ({**ROUTE, "shadows": [{}] * 1001}, "shadows: at most 1,000 items"),
    ],
)
def test_a_route_beyond_the_bounds_is_refused_naming_them(route: Any, says: str) -> None:
    with pytest.raises(ConfigError, match=says):
        parse_route(route)
