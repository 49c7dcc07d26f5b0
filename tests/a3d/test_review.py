"""``a3d review``: the recording Rerun's verifier accepts, the layout's inputs, the viewer
found next to the interpreter, the web viewer served to a browser, and one-line errors
when no viewer can start."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from a3d import msgs
from a3d.cli import main
from a3d.flight_log import SUMMARY_METADATA, FlightLogReader, FlightLogWriter
from a3d.log_channels import MAP_ATTACHMENT
from a3d.mode_changes import COMMANDED, is_alert
from a3d.review.map import nice_length
from a3d.review.recording import summary_text
from a3d.review.session import record

T0 = 1_000_000_000
OFFBOARD = msgs.FlightMode.FLIGHT_MODE_OFFBOARD


def _flight(path: Path, frames: bool = True, summary: bool = True) -> None:
    w = FlightLogWriter(path, metadata={"route": "test", "policy": "fixed"}, monotonic_ns=T0)
    w.attach(
        MAP_ATTACHMENT,
        "application/json",
        json.dumps(
            {
                "lines": [{"name": "centreline", "points_ne_m": [[0, 0], [50, 0], [50, 30]]}],
                "polygons": [{"name": "pole", "points_ne_m": [[10, 2], [10, 3], [11, 3], [11, 2]]}],
            }
        ).encode(),
        T0,
    )
    img = np.zeros((448, 448), np.uint8)
    cv2.line(img, (224, 447), (224, 200), 255, 5)
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    for i in range(60):
        t = T0 + i * 100_000_000
        if frames:
            w.write_image(t, jpeg)
        act = msgs.SchedulerAction(
            timestamp_ns=t,
            resolution_px=448 if i < 30 else 224,
            location=msgs.Location.LOCATION_EDGE,
            jpeg_quality=95,
            policy="fixed",
        )
        w.write("/scheduler/action", act)
        steer = 0.1 * np.sin(i / 5)
        w.write(
            "/nav/decision",
            msgs.NavDecision(
                timestamp_ns=t + 50_000_000,
                capture_time_ns=t,
                ready_time_ns=t + 50_000_000,
                applied_time_ns=t + 60_000_000,
                steering_rad=steer,
                collision_prob=0.1,
                action=act,
                location=msgs.Location.LOCATION_EDGE,
            ),
        )
        w.write(
            "/analysis/truth",
            msgs.DecisionTruth(
                timestamp_ns=t + 60_000_000,
                steering_rad=steer,
                truth_steering_rad=steer + 0.05,
                error_rad=0.05,
                success=True,
            ),
        )
        w.write(
            "/sim/vehicle_pose",
            msgs.VehicleState(
                timestamp_ns=t, position_ned_m=msgs.Vector3(x=i * 0.5, y=0.0, z=-2.5)
            ),
        )
        w.write(
            "/link/sample", msgs.LinkSample(timestamp_ns=t, bandwidth_mbit_s=3.0, source="transfer")
        )
        w.write("/analysis/qon", msgs.QonWindow(timestamp_ns=t, qon=0.8))
    w.write(
        "/vehicle/mode",
        msgs.FlightModeChange(
            timestamp_ns=T0 + 5_000_000_000,
            previous=OFFBOARD,
            current=msgs.FlightMode.FLIGHT_MODE_POSCTL,
            reason="pilot takeover",
        ),
    )
    if summary:
        w.add_metadata(
            SUMMARY_METADATA,
            {"outcome": "finished", "end_reason": "reached the end", "qon": "0.9123"}
            | {"distance_m": "29.50", "duration_s": "6.00", "decisions": "60"},
        )
    w.close()


def _rerun() -> str:
    return shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")


def test_review_save_is_a_valid_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log)
    out = tmp_path / "flight.rrd"
    assert main(["review", str(log), "--save", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "messages on" in printed and "Rerun 0." in printed  # names the viewer version
    assert out.stat().st_size > 10_000
    res = subprocess.run(
        [_rerun(), "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_what_the_layout_is_made_of(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log)
    found = record(log, tmp_path / "f.rrd", quiet=True).found
    assert found.has_frames and found.has_map and found.summary_found
    # every plot has data and headroom above it for its legend
    lo, hi = found.plot_ranges["steering"]
    assert lo < -0.1 and hi > 0.15 + 0.13  # truth + epsilon is inside
    assert set(found.plot_ranges) >= {"steering", "action", "link", "qon"}
    (x0, x1), (y0, y1) = found.map_bounds  # type: ignore[misc]
    assert x0 < 0 < 30 < x1 and y0 < -50 < 0 < y1  # the whole route, north up
    assert 5.9 < found.duration_s < 6.1


def test_a_log_without_frames_or_summary_says_so(tmp_path: Path) -> None:
    log = tmp_path / "virtual.mcap"
    _flight(log, frames=False, summary=False)
    found = record(log, tmp_path / "v.rrd", quiet=True).found
    assert not found.has_frames and not found.summary_found
    text, ok = summary_text(FlightLogReader(log))
    assert not ok and "no flight summary" in text


def test_the_summary_shows_the_verdict(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log)
    text, ok = summary_text(FlightLogReader(log))
    assert ok
    assert "**finished**: reached the end" in text
    assert "0.912" in text and "29.5 m" in text and "60" in text


def test_mode_changes_are_alerts_only_when_the_app_did_not_ask() -> None:
    from onboard.core.supervisor import is_alarm, mode_change_reason

    def change(prev: int, cur: int, reason: str) -> msgs.FlightModeChange:
        return msgs.FlightModeChange(previous=prev, current=cur, reason=reason)  # type: ignore[arg-type]

    m = msgs.FlightMode
    assert is_alert(change(OFFBOARD, m.FLIGHT_MODE_POSCTL, "pilot takeover"))
    assert is_alert(change(OFFBOARD, m.FLIGHT_MODE_HOLD, "event loop stalled: hold"))
    assert is_alert(change(OFFBOARD, m.FLIGHT_MODE_RTL, "left offboard: autopilot failsafe"))
    assert not is_alert(change(m.FLIGHT_MODE_HOLD, OFFBOARD, COMMANDED))
    assert not is_alert(change(OFFBOARD, m.FLIGHT_MODE_LAND, COMMANDED))
    assert not is_alert(change(m.FLIGHT_MODE_TAKEOFF, m.FLIGHT_MODE_HOLD, ""))
    # the same verdict as the flight controller's log level, on the reasons it gives
    modes = list(msgs.FlightMode.values())
    for prev in modes:
        for cur in modes:
            for expected in (set(), {cur}):
                for guard in ("", "event loop stalled: hold"):
                    why = mode_change_reason(prev, cur, expected, guard)  # type: ignore[arg-type]
                    assert is_alert(change(prev, cur, why)) == is_alarm(why), (prev, cur, why)


@given(st.floats(1.0, 1e5))
def test_the_scale_bar_is_a_round_fifth_of_the_map(span_m: float) -> None:
    length = nice_length(span_m)
    mantissa = length / 10 ** math.floor(math.log10(length) + 1e-9)
    assert any(math.isclose(mantissa, k) for k in (1.0, 2.0, 5.0))
    assert span_m / 5 / 2.5 <= length <= span_m / 5 * 2.5


def test_review_of_a_missing_log_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["review", str(tmp_path / "nope.mcap"), "--save", str(tmp_path / "x.rrd")]) == 2
    assert "flight log" in (err := capsys.readouterr().err) and "does not exist" in err


def _a3d(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "a3d.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_no_display_is_a_one_line_error_with_a_hint(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log, frames=False)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = _a3d("review", str(log), env=env)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "no display" in res.stderr and "--web" in res.stderr


def test_no_viewer_anywhere_is_a_one_line_error(tmp_path: Path) -> None:
    # An interpreter with no rerun beside it and a PATH without one.
    bare = tmp_path / "bin"
    bare.mkdir()
    (bare / "python").symlink_to(sys.executable)
    env = dict(os.environ, PATH=str(bare), PYTHONPATH=os.pathsep.join(sys.path))
    log = tmp_path / "flight.mcap"
    _flight(log, frames=False)
    res = subprocess.run(
        [str(bare / "python"), "-m", "a3d.cli", "review", str(log)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert res.returncode == 2, res.stdout + res.stderr
    assert "no Rerun viewer next to" in res.stderr and "pip install rerun-sdk==" in res.stderr


def _free_port_pair() -> int:
    """A port P with P + 1 free too (`review --web` serves the recording on --port + 1):
    an ephemeral port's neighbour may belong to another process on a busy machine."""
    for _ in range(100):
        with socket.socket() as a, socket.socket() as b:
            a.bind(("127.0.0.1", 0))
            port = int(a.getsockname()[1])
            try:
                b.bind(("127.0.0.1", port + 1))
            except (OSError, OverflowError):  # taken, or past 65535
                continue
            return port
    raise AssertionError("no two adjacent free ports on 127.0.0.1")


def test_web_serves_the_recording_to_a_browser_and_stops_cleanly(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log, frames=False)
    port = _free_port_pair()
    proc = subprocess.Popen(
        [sys.executable, "-m", "a3d.cli", "review", str(log), "--web", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        url = ""
        deadline = time.monotonic() + 90
        while not url and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.strip().startswith("open http"):
                url = line.split("open", 1)[1].strip()
        assert url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"), (
            url
        )
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read(2000).lower()
        with socket.create_connection(("127.0.0.1", port + 1), timeout=5):
            pass  # the recording's gRPC server listens too
    finally:
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2)  # the viewer is gone


def test_web_on_a_taken_port_is_a_one_line_error(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log, frames=False)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = _a3d("review", str(log), "--web", "--port", str(port))
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "web viewer did not start" in res.stderr and "--port" in res.stderr
