"""``a3d review --save`` produces a recording that Rerun's own verifier accepts."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from a3d import msgs
from a3d.cli import main
from a3d.flight_log import FlightLogWriter
from a3d.review import MAP_ATTACHMENT

T0 = 1_000_000_000


def _flight(path: Path) -> None:
    w = FlightLogWriter(path, metadata={"route": "test"}, monotonic_ns=T0)
    w.attach(
        MAP_ATTACHMENT,
        "application/json",
        json.dumps(
            {
                "lines": [{"name": "centreline", "points_ne_m": [[0, 0], [50, 0], [50, 30]]}],
                "polygons": [{"name": "pole", "points_ne_m": [[10, 2], [10, 3], [11, 3], [11, 2]]}],
            }
        ).encode(),
    )
    img = np.zeros((448, 448), np.uint8)
    cv2.line(img, (224, 447), (224, 200), 255, 5)
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    for i in range(60):
        t = T0 + i * 100_000_000
        w.write_image(t, jpeg)
        act = msgs.SchedulerAction(
            timestamp_ns=t,
            resolution_px=448 if i < 30 else 224,
            location=msgs.Location.LOCATION_EDGE,
            jpeg_quality=95,
            policy="fixed",
        )
        w.write("/scheduler/action", act)
        w.write(
            "/nav/decision",
            msgs.NavDecision(
                timestamp_ns=t + 50_000_000,
                capture_time_ns=t,
                ready_time_ns=t + 50_000_000,
                applied_time_ns=t + 60_000_000,
                steering_rad=0.1 * np.sin(i / 5),
                collision_prob=0.1,
                action=act,
                location=msgs.Location.LOCATION_EDGE,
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
            previous=msgs.FlightMode.FLIGHT_MODE_OFFBOARD,
            current=msgs.FlightMode.FLIGHT_MODE_POSCTL,
            reason="pilot takeover",
        ),
    )
    w.close()


def test_review_save_is_a_valid_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "flight.mcap"
    _flight(log)
    out = tmp_path / "flight.rrd"
    assert main(["review", str(log), "--save", str(out)]) == 0
    assert "messages on" in capsys.readouterr().out
    assert out.stat().st_size > 10_000
    rerun = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    res = subprocess.run(
        [rerun, "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_review_of_a_missing_log_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["review", str(tmp_path / "nope.mcap"), "--save", str(tmp_path / "x.rrd")]) == 2
    assert "cannot read flight log" in capsys.readouterr().err
