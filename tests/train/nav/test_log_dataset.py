"""Training data from flight logs: labels at the logged pose, drops counted, bad logs refused."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from a3d import msgs
from a3d.cli import main
from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader, FlightLogWriter
from a3d.geo import GeoOrigin
from a3d.log_channels import location_fix
from a3d.log_stream import LogStream
from sim.world.camera import DronePose
from sim.world.labels import labels_for
from sim.world.route_import import CentrelineRoute, centreline_route
from sim.world.route_io import parse_route
from train.nav import log_labels as ll
from train.nav.data import load_shards
from train.nav.log_dataset import LogDatasetConfig, flown_centreline, write_log_dataset

BEND = {
    "schema": "a3d.route/1",
    "name": "bend",
    "road": {"width_m": 6.0, "surface": {"kind": "asphalt"}},
    "centreline": [
        {"type": "straight", "length_m": 12},
        {"type": "arc", "radius_m": 15, "angle_deg": 60},
        {"type": "straight", "length_m": 20},
    ],
    "markings": {"centre": {"style": "dashed"}, "edges": {"style": "solid"}},
}
STRAIGHT = {**BEND, "name": "straight", "centreline": [{"type": "straight", "length_m": 60}]}


def _png(value: int = 128) -> bytes:
    img = np.full((480, 640), value, np.uint8)
    img[:, ::7] = 255 - value
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _state(t_ns: int, n: float, e: float, yaw: float, alt: float = 2.5, air: bool = True) -> Any:
    return msgs.VehicleState(
        timestamp_ns=t_ns,
        position_ned_m=msgs.Vector3(x=n, y=e, z=-alt),
        yaw_rad=yaw,
        pitch_rad=math.nan,
        roll_rad=0.0,
        in_air=air,
    )


def test_labels_match_the_simulators_on_a_virtual_log(tmp_path: Path) -> None:
    """A virtual flight of the geometric pilot with a bias: each frame's decision is the
    simulator's label at the frame's own pose plus the bias, so the dataset's label (at
    the pose interpolated from /sim/vehicle_pose) must be the decision minus the bias."""
    from sim.flight.spec import FlightSpec
    from sim.flight.virtual_flight import run_virtual_flight

    route = tmp_path / "bend.json"
    route.write_text(json.dumps(BEND))
    log = tmp_path / "flight.mcap"
    bias = 0.05
    spec = FlightSpec(
        route=str(route),
        clock="virtual",
        forced_latency_s=0.1,
        pilot=f"label:1,bias={bias}",
        log_frames="png",
        log=log,
        time_limit_s=8.0,
    )
    run_virtual_flight(spec)
    out = tmp_path / "ds"
    m = write_log_dataset([log], out, centreline_route(str(route)), LogDatasetConfig(val_frac=0))
    assert m["collision_labels"] == "route" and m["frames"] > 40
    decided = {
        r.msg.capture_time_ns: r.msg.steering_rad  # type: ignore[attr-defined]
        for r in FlightLogReader(log).messages("/nav/decision")
    }
    frames = {r.time_ns: r.msg for r in FlightLogReader(log).messages("/camera/image")}
    z = np.load(out / "train" / "shard-00000.npz")
    errors = [
        float(z["steering_rad"][i]) - (decided[int(t)] - bias)
        for i, t in enumerate(z["capture_time_ns"])
        if int(t) in decided
    ]
    assert len(errors) > 40
    assert max(abs(e) for e in errors) < 2e-3  # the pose interpolated at 30 Hz, float32
    # the bend is in the data (0.098 rad of range under the pursuit law, > 0.1 under dronet)
    assert np.ptp(z["steering_rad"]) > 0.05
    first = frames[int(z["capture_time_ns"][0])]
    img = cv2.imdecode(np.frombuffer(first.data, np.uint8), cv2.IMREAD_GRAYSCALE)  # type: ignore[attr-defined]
    assert img is not None and np.array_equal(z["images"][0], img)  # a 448 px render, kept as it is
    data = load_shards([out / "train" / "shard-00000.npz"])
    assert data.collision_known is not None and data.collision_known.all()


def _synthetic_log(path: Path, frames: list[tuple[float, bytes]], states: list[Any]) -> Path:
    w = FlightLogWriter(path, monotonic_ns=0, unix_ns=1_700_000_000_000_000_000)
    events: list[tuple[int, int, Any]] = [(s.timestamp_ns, 0, s) for s in states]
    events += [(round(t * 1e9), 1, data) for t, data in frames]
    for t_ns, kind, x in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            w.write("/vehicle/state", x)
        else:
            w.write_image(t_ns, x, "png")
    w.close()
    return path


def test_dropped_frames_are_counted_by_reason(tmp_path: Path) -> None:
    """Frames every 0.1 s for 10 s; poses at 10 Hz from 1 s, on the ground until 2 s,
    none from 4 to 5 s, 5 m off the road from 6 to 7 s; one frame that is not an image."""
    states = []
    for k in range(10, 100):
        t = k / 10
        if 4.0 <= t < 5.0:
            continue
        off = 5.0 if 6.0 <= t < 7.0 else 0.0
        states.append(_state(round(t * 1e9), 3.0 * t, off, 0.0, air=t >= 2.0))
    frames = [(k / 10 + 0.05, _png()) for k in range(100)]
    frames[85] = (8.55, b"not an image")
    log = _synthetic_log(tmp_path / "f.mcap", frames, states)
    route = CentrelineRoute(parse_route(STRAIGHT))
    cfg = LogDatasetConfig(label=ll.LogLabelConfig(max_pose_age_s=0.2), val_frac=0)
    m = write_log_dataset([log], tmp_path / "ds", route, cfg)
    (r,) = m["logs"]
    # No pose: 0.05 .. 0.75 (0.85 and 0.95 take the pose at 1.0, within 0.2 s). Not
    # flying: 0.85 .. 1.95 (1.95 lies between a pose on the ground and one in the air).
    # Too old: 4.15 .. 4.75 (3.95, 4.05 take the pose at 3.9; 4.85 the one at 5.0).
    # Off the road: 6.05 .. 6.85 (5.95 and 6.95 interpolate to 2.5 m off: within the
    # 3 m half width). And the frame that is not an image.
    assert r["dropped"] == {
        ll.NO_POSE: 8,
        ll.NOT_FLYING: 12,
        ll.POSE_TOO_OLD: 7,
        ll.OFF_CENTRELINE: 9,
        ll.UNDECODABLE: 1,
    }
    assert r["frames"] == 100 and r["labelled"] == 100 - 37
    assert m["collision_labels"] == "route"
    data = load_shards(sorted((tmp_path / "ds" / "train").glob("*.npz")))
    assert len(data) == 63 and data.images.shape[1:] == (448, 448)


def test_collision_marks_and_masks(tmp_path: Path) -> None:
    states = [_state(round(k / 10 * 1e9), 0.3 * k, 0.0, 0.0) for k in range(100)]
    frames = [(k / 10 + 0.05, _png()) for k in range(100)]
    log = _synthetic_log(tmp_path / "m.mcap", frames, states)
    gpx_free = CentrelineRoute(parse_route(STRAIGHT), kind="drawn", origin=None)
    cfg = LogDatasetConfig(val_frac=0)
    m = write_log_dataset([log], tmp_path / "none", gpx_free, cfg)
    assert m["collision_labels"] == "none"
    d = load_shards(sorted((tmp_path / "none" / "train").glob("*.npz")))
    assert d.collision_known is not None and not d.collision_known.any()
    marks = tmp_path / "marks.csv"
    marks.write_text("log,start_s,end_s\nm.mcap,2.0,3.0\n")
    m = write_log_dataset([log], tmp_path / "marks", gpx_free, cfg, marks)
    d = load_shards(sorted((tmp_path / "marks" / "train").glob("*.npz")))
    assert m["collision_labels"] == "marks" and d.collision_known is not None
    assert d.collision_known.all() and int(d.collision.sum()) == 10  # 2.05 .. 2.95


def test_bad_logs_are_refused_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    route = tmp_path / "straight.json"
    route.write_text(json.dumps(STRAIGHT))
    text = tmp_path / "notes.mcap"
    text.write_text("not a log")
    no_frames = _synthetic_log(tmp_path / "no_frames.mcap", [], [_state(0, 0, 0, 0)])
    no_pose = _synthetic_log(tmp_path / "no_pose.mcap", [(0.1, _png())], [])
    far = _synthetic_log(
        tmp_path / "far.mcap",
        [(k / 10, _png()) for k in range(20)],
        [_state(round(k / 10 * 1e9), 0.0, 40.0, 0.0) for k in range(20)],
    )
    cases = {
        text: "is not an MCAP file",
        no_frames: "no camera frames (/camera/image): record the flight with --log-frames",
        no_pose: "no pose to label with: the log has no /vehicle/state",
        far: "none of its 20 frames could be labelled (most: off the centreline",
    }
    for log, why in cases.items():
        argv = ["model", "dataset", "--from-log", str(log), "--route", str(route)]
        assert main([*argv, "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert why in err and "\n" not in err, err


def test_a_truncated_log_streams_what_is_whole(tmp_path: Path) -> None:
    states = [_state(round(k / 10 * 1e9), 0.3 * k, 0.0, 0.0) for k in range(200)]
    frames = [(k / 10 + 0.05, _png(k % 200)) for k in range(200)]
    log = _synthetic_log(tmp_path / "t.mcap", frames, states)
    cut = tmp_path / "cut.mcap"
    data = log.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    stream = LogStream(cut)
    got = list(stream.records("/camera/image"))
    assert stream.truncated and 0 < len(got) < 200
    assert "/camera/image" in stream.topics()
    m = write_log_dataset(
        [cut], tmp_path / "ds", CentrelineRoute(parse_route(STRAIGHT)), LogDatasetConfig()
    )
    assert m["logs"][0]["truncated"] and m["frames"] > 0


def test_a_flown_centreline_and_global_positions(tmp_path: Path) -> None:
    """Flights weaving around a bend's centre (logged with global positions only, as on
    a vehicle) give back that centre, and labels on it agree with the route's own."""
    truth = parse_route(BEND)
    origin = GeoOrigin(47.3977, 8.5456, 488.0)
    logs = []
    for k, phase in enumerate((0.0, math.pi)):
        w = FlightLogWriter(tmp_path / f"g{k}.mcap", monotonic_ns=0, unix_ns=10**18)
        s = np.linspace(0.0, truth.length_m, 400)
        for i, si in enumerate(s):
            t_ns = round(i * 0.1 * 1e9)
            p = truth.pose_at(float(si))
            lat = 0.8 * math.sin(si / 4.0 + phase)
            rn, re = p.right
            n, e = p.north_m + lat * rn, p.east_m + lat * re
            st = _state(t_ns, n + 100.0, e - 50.0, p.heading_rad)  # another local origin
            w.write("/vehicle/state", st)
            la, lo, _ = origin.to_global(n, e, 0.0)
            fix = location_fix(la, lo, 490.5, t_ns + w.offset_ns)
            assert fix is not None
            w.write("/vehicle/location", fix, t_ns)
            if i % 4 == 0:
                w.write_image(t_ns + 10_000_000, _png(), "png")
        w.close()
        logs.append(w.path)
    flown = flown_centreline(logs, "gps", 6.0, 2.0, 1.0)
    assert flown.kind == "flown" and flown.origin is not None
    fo = flown.origin
    q = flown.route.centreline.sample_ne(np.linspace(3.0, flown.route.length_m - 3.0, 80))
    dev = []
    for n, e in q:  # back into the truth's frame through the geodetic origin
        la, lo, _ = fo.to_global(float(n), float(e), 0.0)
        tn, te, _ = origin.to_local(la, lo, 0.0)
        dev.append(truth.project(tn, te).distance_m)
    assert max(dev) < 0.3
    m = write_log_dataset(logs, tmp_path / "ds", flown, LogDatasetConfig(val_frac=0))
    assert m["logs"][0]["pose"] == "gps" and m["collision_labels"] == "none"
    assert m["logs"][0]["dropped"].get(ll.BEYOND_END, 0) > 0  # the last 16 m
    z = np.load(tmp_path / "ds" / "train" / "shard-00000.npz")
    # the same frames labelled on the true route from the true poses
    s_hint = None
    for i in range(0, len(z["steering_rad"]), 5):
        t = int(z["capture_time_ns"][i]) - 10_000_000
        si = float(np.linspace(0.0, truth.length_m, 400)[round(t / 1e8)])
        p = truth.pose_at(si)
        lat = 0.8 * math.sin(si / 4.0)
        rn, re = p.right
        pose = DronePose(p.north_m + lat * rn, p.east_m + lat * re, -2.5, p.heading_rad)
        want = labels_for(truth, pose, s_hint).steering_rad
        assert abs(float(z["steering_rad"][i]) - want) < 0.05


def test_refusals_of_the_options(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="max pose age"):
        ll.LogLabelConfig(max_pose_age_s=0.0)
    with pytest.raises(ConfigError, match="val-frac"):
        LogDatasetConfig(val_frac=0.9)


def test_validation_blocks_come_early_and_differ_between_logs() -> None:
    from train.nav.log_dataset import is_val_block

    def val(log_index: int, blocks: int, frac: float = 0.1) -> list[int]:
        return [b for b in range(blocks) if is_val_block(b, log_index, frac)]

    assert val(0, 30) == [4, 14, 24]  # a tenth, the first within a minute
    assert val(0, 8) == [4]  # an 80 s demonstration has one
    assert val(1, 8) == [3] and val(2, 8) == [2]  # the next logs: other stretches
    assert len(val(0, 100, 0.25)) == 25
    assert val(0, 10, 0.0) == []
