"""The geometric pilot: the frame pose's labels as the decision, in virtual time only."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader
from a3d.nav.preprocess import CENTRE_SQUARE
from sim.flight.spec import FlightSpec
from sim.flight.virtual_flight import run_virtual_flight
from sim.geometric_pilot import GeometricPilot, PilotSpec
from sim.world.camera import DronePose
from sim.world.labels import LabelConfig, labels_for
from sim.world.route_io import load_route
from tests.hil.test_flight import ROUTE


@pytest.mark.parametrize(
    ("text", "kind", "gain"),
    [("model", "model", 1.0), ("label", "label", 1.0), ("label:0.6", "label", 0.6)],
)
def test_pilot_names_parse(text: str, kind: str, gain: float) -> None:
    p = PilotSpec.parse(text)
    assert (p.kind, p.gain) == (kind, gain)
    assert (p.bias_rad, p.noise_rad, p.labels) == (0.0, 0.0, LabelConfig())


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("label:0.8,bias=-0.05,noise=0.1", (0.8, -0.05, 0.1, 8.0, 16.0)),
        ("label:bias=0.03", (1.0, 0.03, 0.0, 8.0, 16.0)),
        ("label:near=5,far=12", (1.0, 0.0, 0.0, 5.0, 12.0)),
        ("label: 1.2 , noise=0.05", (1.2, 0.0, 0.05, 8.0, 16.0)),
    ],
)
def test_an_imperfect_perceiver_parses(text: str, want: tuple[float, ...]) -> None:
    p = PilotSpec.parse(text)
    got = (p.gain, p.bias_rad, p.noise_rad, p.labels.lookahead_m, p.labels.far_lookahead_m)
    assert got == want
    assert p.noise_corr_m == 0.0  # white unless asked
    assert PilotSpec.parse("label:noise=0.1,corr=20").noise_corr_m == 20.0


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("oracle", "use 'model'"),
        ("model:2", "use 'model'"),
        ("label:", "a number"),
        ("label:x", "a number"),
        ("label:0", r"\(0, 5\]"),
        ("label:-1", r"\(0, 5\]"),
        ("label:nan", r"\(0, 5\]"),
        ("label:6", r"\(0, 5\]"),
        ("label:1,bias=2", r"bias must be in \[-1, 1\] rad"),
        ("label:noise=-0.1", r"noise must be in \[0, 1\] rad"),
        ("label:near=0", r"near must be in \(0, 100\] m"),
        ("label:noise=0.1,corr=-1", r"corr must be in \[0, 1000\] m"),
        ("label:bias=0.1,bias=0.2", "each once"),
        ("label:1,2", "is not one of K"),
        ("label:offset=1", "is not one of K"),
        ("label:bias=x", "bias must be a number"),
    ],
)
def test_bad_pilot_names_say_what_is_accepted(text: str, why: str) -> None:
    with pytest.raises(ConfigError, match=why):
        PilotSpec.parse(text)


def test_the_label_pilot_needs_the_virtual_clock() -> None:
    with pytest.raises(ConfigError, match="--clock virtual"):
        FlightSpec(pilot="label")
    assert FlightSpec(pilot="label:0.5", clock="virtual").pilot == "label:0.5"


@settings(max_examples=40, deadline=None)
@given(
    s=st.floats(0.0, 290.0),
    lateral=st.floats(-2.0, 2.0),
    yaw_error=st.floats(-1.0, 1.0),
    gain=st.floats(0.1, 2.0),
)
def test_the_pilot_decides_the_pose_labels(
    s: float, lateral: float, yaw_error: float, gain: float
) -> None:
    route = load_route("campus")
    c = route.pose_at(s)
    rn, re = c.right
    pose = DronePose.level(
        c.north_m + lateral * rn, c.east_m + lateral * re, c.heading_rad + yaw_error
    )
    out = GeometricPilot(route, gain).decide(pose)
    lab = labels_for(route, pose)
    assert out.steering_rad == pytest.approx(gain * lab.steering_rad, abs=1e-12)
    assert out.collision_prob == float(lab.collision)


def test_the_imperfect_perceiver_adds_its_bias_and_seeded_noise() -> None:
    route = load_route("campus")
    poses = [
        DronePose.level(p.north_m, p.east_m, p.heading_rad)
        for p in (route.pose_at(s) for s in np.linspace(0.0, 280.0, 400))
    ]
    truth = np.array([labels_for(route, p).steering_rad for p in poses])

    def errors(seed: int) -> np.ndarray:
        pilot = GeometricPilot(route, bias_rad=0.05, noise_rad=0.1, seed=seed)
        return np.array([pilot.decide(p).steering_rad for p in poses]) - truth

    e = errors(3)
    assert abs(e.mean() - 0.05) < 3 * 0.1 / np.sqrt(len(e))  # the bias, within the noise
    assert 0.08 < e.std() < 0.12
    np.testing.assert_array_equal(errors(3), e)  # the flight's seed gives its draw again
    assert not np.array_equal(errors(4), e)


@pytest.mark.parametrize("corr_m", [2.0, 10.0])
def test_correlated_noise_keeps_its_size_and_decays_over_its_length(corr_m: float) -> None:
    """corr=L: the error persists along the road (a model's error comes from what it sees)
    with the same spread as white noise; its correlation falls to 1/e over L metres."""
    route = load_route("campus")
    step_m = 0.25  # a decision every 0.25 m (3 m/s at 12 Hz)
    s_grid = np.arange(0.0, 280.0, step_m)
    poses = [
        DronePose.level(p.north_m, p.east_m, p.heading_rad) for p in map(route.pose_at, s_grid)
    ]
    truth = np.array([labels_for(route, p).steering_rad for p in poses])
    runs = []
    for seed in range(8):
        pilot = GeometricPilot(route, noise_rad=0.1, seed=seed, noise_corr_m=corr_m)
        runs.append(np.array([pilot.decide(p).steering_rad for p in poses]) - truth)
    e = np.stack(runs)
    assert 0.08 < e.std() < 0.12
    lag = round(corr_m / step_m)
    rho = np.mean(e[:, lag:] * e[:, :-lag]) / np.mean(e * e)
    assert abs(rho - np.exp(-1.0)) < 0.1
    # hovering in place keeps the error: the same pose twice, the same decision
    pilot = GeometricPilot(route, noise_rad=0.1, seed=0, noise_corr_m=corr_m)
    assert pilot.decide(poses[10]).steering_rad == pilot.decide(poses[10]).steering_rad
    white = GeometricPilot(route, noise_rad=0.1, seed=0)
    assert white.decide(poses[10]).steering_rad != white.decide(poses[10]).steering_rad


def test_the_look_ahead_points_move_the_label() -> None:
    route = load_route("campus")
    c = route.pose_at(30.0)  # on the first straight, 15 m before a 90-degree bend
    rn, re = c.right
    pose = DronePose.level(c.north_m + rn, c.east_m + re, c.heading_rad)  # 1 m right
    default = GeometricPilot(route).decide(pose).steering_rad
    near = GeometricPilot(route, labels=PilotSpec.parse("label:near=4,far=8").labels)
    # a nearer point turns harder back to the centre, and the far point is not in the bend
    assert near.decide(pose).steering_rad < default < 0.0


class _NoModel:
    """An engine that must not be asked: with the label pilot no decision is the model's."""

    kind = "none"
    crop = CENTRE_SQUARE  # what the link probe's frame is cut to

    def served_px(self, requested_px: int) -> int:
        return requested_px

    def infer(self, image: Any, resolution_px: int) -> Any:
        raise AssertionError("the model was asked for a decision")

    def close(self) -> None:
        pass


def _straight_flight(tmp: Path, pilot: str, **kw: Any) -> FlightSpec:
    route = tmp / "straight.json"
    route.write_text(json.dumps(ROUTE))
    return FlightSpec(
        route=str(route), clock="virtual", pilot=pilot, log=tmp / f"{pilot}.mcap", **kw
    )


def test_a_label_flight_is_decided_by_the_pilot_alone(tmp_path: Path) -> None:
    spec = _straight_flight(tmp_path, "label:0.5", forced_latency_s=0.1)
    s = run_virtual_flight(spec, _NoModel())  # type: ignore[arg-type]
    assert s.completed and s.decisions > 0
    log = FlightLogReader(s.log_path)
    assert log.metadata["a3d.flight"]["pilot"] == "label:0.5"
    truths = [r.msg for r in log.messages("/analysis/truth")]
    assert len(truths) == s.decisions
    # the ideal decision is the pilot's at the apply pose, so it stays near the decision
    assert max(abs(t.steering_rad - t.truth_steering_rad) for t in truths) < 0.1


def test_the_route_writer_keeps_only_what_the_pilot_flies(tmp_path: Path) -> None:
    """look-1000101 puts a pole at the edge of an S-bend: the pilot stops there for good."""
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[2]
    run = subprocess.run(
        [
            sys.executable,
            str(repo / "scripts" / "write_other_look_routes.py"),
            "--count",
            "2",
            "--flyable-at-s",
            "0.1",
            "--out",
            str(tmp_path),
        ],
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in tmp_path.glob("*.json")) == [
        "look-1000100.json",
        "look-1000102.json",
    ]
    assert "skipped look-1000101: the geometric pilot's flight ended: stalled at s =" in run.stderr


def test_an_offloading_label_flight_still_sends_frames(tmp_path: Path) -> None:
    """The pilot decides, but the link carries real JPEGs: their size sets the transfer."""
    spec = _straight_flight(tmp_path, "label", policy="fixed", action="224/edge-q60")
    s = run_virtual_flight(spec)
    assert s.completed and s.offload_ratio > 0.8
    sent = [r.msg for r in FlightLogReader(s.log_path).messages("/nav/decision")]
    assert sent and all(d.request_bytes > 0 for d in sent if d.sent_time_ns)


def test_a_noisy_perceiver_flight_is_its_seed(tmp_path: Path) -> None:
    """The noise is drawn from the flight's seed: a study's seeds are independent draws
    and a row is flown again to the bit."""

    def steering(seed: int, name: str, pilot: str = "label:noise=0.05") -> list[float]:
        spec = _straight_flight(tmp_path, pilot, forced_latency_s=0.1, seed=seed, time_limit_s=8.0)
        spec = dataclasses.replace(spec, log=tmp_path / f"{name}.mcap")
        s = run_virtual_flight(spec, _NoModel())  # type: ignore[arg-type]
        return [r.msg.steering_rad for r in FlightLogReader(s.log_path).messages("/nav/decision")]

    first = steering(1, "a")
    assert len(first) > 20
    assert steering(1, "b") == first
    assert steering(2, "c") != first
    # ... and only the noise: without it the two seeds fly alike
    assert steering(1, "d", "label") == steering(2, "e", "label")
