"""Flight logs: round trip, monotonic times back exactly, crash tail, bad files."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from a3d import msgs
from a3d.errors import ConfigError
from a3d.flight_log import BackgroundFlightLog, FlightLogReader, FlightLogWriter

T0 = 5_000_000_000


def _write_flight(path: Path, n: int = 200, finish: bool = True) -> FlightLogWriter:
    w = FlightLogWriter(
        path,
        metadata={"route": "campus"},
        monotonic_ns=T0,
        unix_ns=1_700_000_000_000_000_000,
        flush_interval_s=0.5,
        chunk_size=4096,
    )
    for i in range(n):
        t = T0 + i * 50_000_000
        w.write("/control/setpoint", msgs.VelocitySetpoint(timestamp_ns=t, forward_m_s=i))
        if i % 10 == 0:
            w.write("/nav/decision", msgs.NavDecision(timestamp_ns=t, steering_rad=math.nan))
            w.write_image(t, b"\xff\xd8fake-jpeg\xff\xd9")
    w.attach("route.json", "application/json", b'{"name": "campus"}')
    if finish:
        w.close()
    else:
        w.flush()
    return w


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    _write_flight(path)
    r = FlightLogReader(path)
    sps = list(r.messages("/control/setpoint"))
    assert len(sps) == 200
    assert sps[3].time_ns == T0 + 3 * 50_000_000  # monotonic time comes back exactly
    assert sps[3].msg.forward_m_s == 3
    d = next(r.messages("/nav/decision")).msg
    assert isinstance(d, msgs.NavDecision) and math.isnan(d.steering_rad)
    assert r.count("/camera/image") == 20
    assert r.flight_metadata()["route"] == "campus"
    assert r.attachments["route.json"] == b'{"name": "campus"}'
    assert not r.truncated


def test_third_party_readers_decode_every_channel(tmp_path: Path) -> None:
    # What Foxglove/Rerun rely on: protobuf schemas embedded, no code of ours needed.
    path = tmp_path / "f.mcap"
    _write_flight(path, n=20)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = {ch.topic: type(m).__name__ for _, ch, _, m in reader.iter_decoded_messages()}
    assert topics == {
        "/control/setpoint": "VelocitySetpoint",
        "/nav/decision": "NavDecision",
        "/camera/image": "CompressedImage",
    }


def test_a_crashed_log_reads_up_to_its_last_chunk(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    w = _write_flight(path, finish=False)  # no footer: as if the process died
    assert not path.exists()  # the name is a whole log's: until then, PATH.partial
    crashed = tmp_path / "copy.mcap"
    shutil.copy(w.writing, crashed)
    with open(crashed, "ab") as f:
        f.write(b"\x05\x00\x00")  # a half-written record
    r = FlightLogReader(crashed)
    assert r.truncated
    assert r.count("/control/setpoint") == 200  # everything flushed survives
    w.close()


def test_background_writer(tmp_path: Path) -> None:
    path = tmp_path / "bg.mcap"
    bg = BackgroundFlightLog(FlightLogWriter(path))
    for i in range(1000):
        bg.write("/control/setpoint", msgs.VelocitySetpoint(timestamp_ns=T0 + i))
    bg.close()
    assert FlightLogReader(path).count("/control/setpoint") == 1000


def test_wrong_type_and_unknown_topic(tmp_path: Path) -> None:
    w = FlightLogWriter(tmp_path / "x.mcap")
    with pytest.raises(TypeError, match=r"carries a3d\.msgs\.VelocitySetpoint"):
        w.write("/control/setpoint", msgs.NavDecision(timestamp_ns=1))
    with pytest.raises(ConfigError, match="unknown topic"):
        w.write("/nope", msgs.NavDecision(timestamp_ns=1))
    w.close()


def test_bad_files_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read flight log"):
        FlightLogReader(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    with pytest.raises(ConfigError, match="not an MCAP file"):
        FlightLogReader(junk)


def test_background_frames_are_encoded_off_the_caller(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    path = tmp_path / "frames.mcap"
    bg = BackgroundFlightLog(FlightLogWriter(path))
    img = (np.arange(64 * 48) % 251).astype(np.uint8).reshape(48, 64)
    bg.write_frame(T0, img, "png")
    bg.write_frame(T0 + 1, img, "jpeg")
    bg.close()
    recs = list(FlightLogReader(path).messages("/camera/image"))
    assert [r.msg.format for r in recs] == ["png", "jpeg"]  # type: ignore[attr-defined]
    back = cv2.imdecode(np.frombuffer(recs[0].msg.data, np.uint8), cv2.IMREAD_GRAYSCALE)  # type: ignore[attr-defined]
    assert np.array_equal(back, img)  # PNG: lossless


# -- Foxglove's channels -----------------------------------------------------------------

MAP = {
    "lines": [{"name": "centreline", "points_ne_m": [[0, 0], [40, 0]], "color": [200, 200, 80]}],
    "polygons": [
        {
            "name": "pole-0",
            "color": [220, 80, 60],
            "height_m": 3.0,
            "points_ne_m": [
                [20 + 0.3 * c, 2 + 0.3 * s] for c, s in ((1, 0), (0, 1), (-1, 0), (0, -1))
            ],
        }
    ],
}

# Reads a log with nothing but mcap and foxglove's own schema classes, as Foxglove does.
FOXGLOVE_ONLY = r"""
import json, sys
from mcap.reader import make_reader
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

classes = {c.DESCRIPTOR.full_name: c for c in
           (CompressedImage, FrameTransforms, LocationFix, PoseInFrame, SceneUpdate)}
out = {"frames": set(), "poses": 0, "entities": [], "images": 0, "fixes": 0, "rates": {}}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        out["rates"][channel.topic] = channel.metadata.get("rate_hz")
        cls = classes.get(schema.name)
        if cls is None:
            continue
        m = cls.FromString(message.data)
        if isinstance(m, FrameTransforms):
            out["frames"] |= {(t.parent_frame_id, t.child_frame_id) for t in m.transforms}
        elif isinstance(m, PoseInFrame):
            out["poses"] += m.frame_id == "world"
        elif isinstance(m, SceneUpdate):
            out["entities"] += [(e.id, len(e.lines), len(e.cylinders)) for e in m.entities]
        elif isinstance(m, CompressedImage):
            out["images"] += m.frame_id == "camera" and m.format == "png"
        elif isinstance(m, LocationFix):
            out["fixes"] += abs(m.latitude - 47.4) < 0.01
assert not any(name == "a3d" or name.startswith("a3d.") for name in sys.modules)
out["frames"] = sorted(out["frames"])
print(json.dumps(out))
"""


def _rotation(q: object) -> np.ndarray:
    """The rotation matrix of a foxglove Quaternion."""
    x, y, z, w = q.x, q.y, q.z, q.w  # type: ignore[attr-defined]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _state(t: int, north: float, yaw: float) -> msgs.VehicleState:
    return msgs.VehicleState(
        timestamp_ns=t, position_ned_m=msgs.Vector3(x=north, y=0.5, z=-2.5), yaw_rad=yaw
    )


def test_foxglove_finds_poses_the_scene_and_the_image_with_its_schemas_alone(
    tmp_path: Path,
) -> None:
    import json
    import subprocess
    import sys

    import cv2

    from a3d.log_channels import location_fix

    path = tmp_path / "fox.mcap"
    w = FlightLogWriter(
        path, metadata={"camera_tilt_down_deg": "10"}, monotonic_ns=T0, unix_ns=10**18
    )
    w.attach("map.json", "application/json", json.dumps(MAP).encode(), T0)
    png = cv2.imencode(".png", np.zeros((8, 8), np.uint8))[1].tobytes()
    for i in range(10):
        t = T0 + i * 100_000_000
        w.write("/vehicle/state", _state(t, i * 0.3, 0.0))
        w.write("/sim/vehicle_pose", _state(t, i * 0.3, 0.01))
        w.write("/vehicle/location", location_fix(47.4, 8.5, 490.0, t + w.offset_ns), t)  # type: ignore[arg-type]
        w.write_image(t, png, "png")
    w.close()
    res = subprocess.run(
        [sys.executable, "-c", FOXGLOVE_ONLY, str(path)], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["frames"] == [["body", "camera"], ["world", "body"]]
    assert out["poses"] == 10 and out["images"] == 10 and out["fixes"] == 10
    assert sorted(out["entities"]) == [["obstacle/pole-0", 1, 1], ["road/centreline", 1, 0]]
    # rate_hz: each topic's nominal rate, as the code that logs it runs
    assert out["rates"]["/tf"] == "10" and out["rates"]["/vehicle/state"] == "10"
    assert out["rates"]["/sim/pose"] == "50" and out["rates"]["/camera/image"] == "0"


def test_channel_rates_can_be_the_measured_ones(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    w = FlightLogWriter(path, monotonic_ns=T0, rates_hz={"/control/setpoint": 32.25})
    w.write("/control/setpoint", msgs.VelocitySetpoint(timestamp_ns=T0))
    w.close()
    with open(path, "rb") as f:
        (ch,) = make_reader(f).get_summary().channels.values()  # type: ignore[union-attr]
    assert ch.metadata["rate_hz"] == "32.2"


def test_the_body_and_camera_frames_point_where_the_drone_looks() -> None:
    from a3d.log_channels import CameraMount, body_pose, camera_in_body, frame_transforms

    north = body_pose(_state(0, 5.0, 0.0))
    assert north is not None
    assert (north.position.x, north.position.y, north.position.z) == (0.5, 5.0, 2.5)  # ENU
    assert np.allclose(_rotation(north.orientation) @ (1, 0, 0), [0, 1, 0])  # nose to the north
    east = body_pose(_state(0, 0.0, math.pi / 2))
    assert east is not None and np.allclose(_rotation(east.orientation) @ (1, 0, 0), [1, 0, 0])
    cam = camera_in_body(CameraMount(tilt_down_deg=30.0, forward_m=0.1, down_m=0.05))
    look = _rotation(cam.orientation) @ (0, 0, 1)  # the optical axis, in body axes
    assert np.allclose(look, [math.cos(math.radians(30)), 0, -math.sin(math.radians(30))])
    assert np.allclose(_rotation(cam.orientation) @ (1, 0, 0), [0, -1, 0])  # image x = right
    assert frame_transforms(msgs.VehicleState(yaw_rad=math.nan), CameraMount(), 0) is None


@given(st.floats(-math.pi, math.pi), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi))
def test_quaternions_are_the_rotations(yaw: float, pitch: float, roll: float) -> None:
    from a3d.log_channels import body_rotation_enu, quaternion

    r = body_rotation_enu(msgs.VehicleState(yaw_rad=yaw, pitch_rad=pitch, roll_rad=roll))
    q = quaternion(r)
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-9)
    back = _rotation(q)
    assert np.allclose(back, r, atol=1e-9)


def test_the_shipped_foxglove_layout_names_logged_topics() -> None:
    import json

    from a3d.topics import TOPICS

    path = Path(__file__).parents[2] / "scripts" / "foxglove" / "a3d_flight_layout.json"
    layout = json.loads(path.read_text())
    named: set[str] = set()
    for cfg in layout["configById"].values():
        named |= set(cfg.get("topics", {}))
        for key in ("followTopic", "topicPath"):
            if key in cfg:
                named.add(cfg[key])
        if "imageTopic" in cfg.get("imageMode", {}):
            named.add(cfg["imageMode"]["imageTopic"])
        named |= {p["value"].split(".", 1)[0] for p in cfg.get("paths", [])}
    assert named and all(TOPICS[t].logged for t in named), named - set(TOPICS)
    panels = json.dumps(layout["layout"])
    assert all(pid in panels for pid in layout["configById"])  # every panel is placed
