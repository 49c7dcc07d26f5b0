"""Device profiles: shipped files load, interpolation, and clear errors for bad files."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest

from a3d.device_profile import (
    load_edge_profile,
    load_onboard_profile,
    load_profile,
    parse_profile,
    profile_to_json,
    shipped_profiles,
)
from a3d.errors import ConfigError


def test_shipped_profiles_load() -> None:
    names = shipped_profiles()
    assert {"jetson_nano", "up_core", "paper_workstation"} <= set(names)
    for name in names:
        p = load_profile(name)
        assert parse_profile(profile_to_json(p)) == p


def test_onboard_paper_numbers() -> None:
    assert load_onboard_profile("jetson_nano").latency(448) == pytest.approx(0.709)
    assert load_onboard_profile("up_core").latency(448) == pytest.approx(0.588)


def test_edge_interpolation_is_monotone_and_clamped() -> None:
    e = load_edge_profile("paper_workstation")
    lat = [e.latency(448, c) for c in (0.5, 0.8, 1.0, 3.0, 4.0, 9.0, 12.0)]
    assert all(b <= a for a, b in itertools.pairwise(lat))
    assert e.latency(448, 1.0) == pytest.approx(0.53)
    assert e.latency(448, 100.0) == e.latency(448, 12.0)
    assert math.isinf(e.latency(448, 0.0))
    # 26.5x from 1 to 10 cores at 448 px, as the paper's Fig. 12
    assert e.latency(448, 1.0) / e.latency(448, 10.0) == pytest.approx(26.5, rel=0.02)


def test_bad_profiles_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no device profile 'nope'"):
        load_profile("nope")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match=r"bad\.json: not valid JSON"):
        load_profile(bad)
    bad.write_text(json.dumps({"name": "x", "kind": "onboard", "latency_s": {"448": -1}}))
    with pytest.raises(ConfigError, match=r"latency_s\[448\]"):
        load_profile(bad)
    with pytest.raises(ConfigError, match="is an edge profile"):
        load_onboard_profile("paper_workstation")


def test_const_profile_forces_one_latency_everywhere() -> None:
    p = load_onboard_profile("const:0.588")
    assert {r: p.latency(r) for r in (448, 224, 112)} == dict.fromkeys((448, 224, 112), 0.588)
    for bad in ("const:0", "const:-1", "const:inf", "const:abc"):
        with pytest.raises(ConfigError, match=r"const|forced latency"):
            load_onboard_profile(bad)


def test_a_resolution_between_measured_ones_is_interpolated_in_pixels() -> None:
    """The original DroNet's 200 px: linear in the pixel count between 112 and 224 px
    (its multiply-adds grow with it); outside the measured range there is no latency."""
    w = (200**2 - 112**2) / (224**2 - 112**2)
    up = load_onboard_profile("up_core")
    assert up.latency(200) == pytest.approx((1 - w) * up.latency(112) + w * up.latency(224))
    assert up.latency(112) < up.latency(200) < up.latency(224)
    e = load_edge_profile("paper_workstation")
    for cores in (1.0, 3.0):
        lo, hi = e.latency(112, cores), e.latency(224, cores)
        assert e.latency(200, cores) == pytest.approx((1 - w) * lo + w * hi)
    assert load_onboard_profile("const:0.1").latency(200) == pytest.approx(0.1)
    for bad in (100, 500):
        with pytest.raises(ConfigError, match=f"no latency for {bad} px"):
            up.latency(bad)
        with pytest.raises(ConfigError, match=f"no latency for {bad} px"):
            e.latency(bad, 1.0)
