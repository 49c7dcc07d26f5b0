"""Flight logs: round trip, monotonic times back exactly, crash tail, bad files."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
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
    crashed = tmp_path / "copy.mcap"
    shutil.copy(path, crashed)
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
