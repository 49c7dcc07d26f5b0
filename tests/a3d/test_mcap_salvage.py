"""A damaged flight log is read up to the damage and on after it, as MCAP's own recovery
does, and the reader says where in one line (issue 34, case 10)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from a3d import msgs
from a3d.flight_log import FlightLogReader, FlightLogWriter
from a3d.mcap_salvage import salvage

T0 = 10**9
N = 2000  # setpoints, 50 ms apart: 100 s of flight in many 4 KiB chunks


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("salvage") / "f.mcap"
    w = FlightLogWriter(path, metadata={"route": "campus"}, monotonic_ns=T0, chunk_size=4096)
    for i in range(N):
        w.write("/control/setpoint", msgs.VelocitySetpoint(timestamp_ns=T0 + i * 50_000_000))
    w.add_metadata("a3d.summary", {"outcome": "completed"})  # after every chunk
    w.close()
    return path.read_bytes()


def _zero(b: bytes, at: int, n: int) -> bytes:
    return b[:at] + bytes(n) + b[at + n :]


def _flip(b: bytes, at: int) -> bytes:
    return b[:at] + bytes([b[at] ^ 0x5A]) + b[at + 1 :]


def _starts(b: bytes) -> list[int]:
    """Byte offsets of the chunks (walking the records of a whole file)."""
    out, pos = [], 8
    while pos + 9 <= len(b):
        (length,) = struct.unpack_from("<Q", b, pos + 1)
        if b[pos] == 0x06:
            out.append(pos)
        if b[pos] == 0x0F:  # data end
            break
        pos += 9 + length
    return out


# (what is done to the file, how many setpoints must survive at least, what the line says)
DAMAGE = [
    ("4 KiB zeroed mid-file", lambda b: _zero(b, len(b) // 2, 4096), N - 300, "damaged at byte"),
    ("bits flipped in a chunk", lambda b: _flip(b, _starts(b)[20] + 100), N - 150, "checksum"),
    ("a chunk's header zeroed", lambda b: _zero(b, _starts(b)[20], 16), N - 150, "no record type"),
    ("a length flipped", lambda b: _flip(b, _starts(b)[20] + 5), N - 150, "damaged at byte"),
    ("cut in the middle", lambda b: b[: len(b) // 2], N // 2 - 150, "ends early at byte"),
]


@pytest.mark.parametrize(("what", "damage", "at_least", "says"), DAMAGE, ids=[d[0] for d in DAMAGE])
def test_a_damaged_log_is_read_around_the_damage_and_says_where(
    whole: bytes,
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    what: str,
    damage: object,
    at_least: int,
    says: str,
) -> None:
    assert callable(damage)
    path = tmp_path / "damaged.mcap"
    path.write_bytes(damage(whole))
    r = FlightLogReader(path)
    got = [m.time_ns for m in r.messages("/control/setpoint")]
    assert r.truncated and r.damage
    assert at_least <= len(got) < N, what  # only what the damage hit is lost
    assert got == sorted(set(got))  # nothing doubled
    if not what.startswith("cut"):  # read on after the damage: the last setpoints are there
        assert got[-1] == T0 + (N - 1) * 50_000_000
        assert r.metadata["a3d.summary"] == {"outcome": "completed"}
    lines = [rec.getMessage() for rec in caplog.records if "damaged.mcap" in rec.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0], lines
    assert says in lines[0], lines[0]
    assert re.search(r"at byte [\d,]+ \((after )?t = [\d.]+", lines[0]), lines[0]  # where, when


def test_a_whole_log_has_no_damage(whole: bytes, tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    path.write_bytes(whole)
    r = FlightLogReader(path)
    assert not r.truncated and not r.damage and r.count("/control/setpoint") == N


def test_the_damaged_chunk_says_which_times_it_held(whole: bytes) -> None:
    at = _starts(whole)[20]
    found = salvage(_flip(whole, at + 100))
    (d,) = found.damage
    assert d.offset == at and d.start_ns is not None and d.end_ns is not None
    assert d.start_ns < d.end_ns


def test_damage_anywhere_never_raises_nor_invents_a_message(whole: bytes, tmp_path: Path) -> None:
    """100 random damages (a zeroed stretch, a flipped byte, a cut), seeded: the reader
    always returns, and every setpoint it gives back is one that was written, once."""
    import random

    rng = random.Random(34)
    written = {T0 + i * 50_000_000 for i in range(N)}
    path = tmp_path / "d.mcap"
    for _ in range(100):
        at = rng.randrange(8, len(whole))
        kind = rng.choice(["zero", "flip", "cut"])
        if kind == "zero":
            data = _zero(whole, at, rng.choice([1, 16, 4096]))
        elif kind == "flip":
            data = _flip(whole, at)
        else:
            data = whole[:at]
        path.write_bytes(data)
        got = [m.time_ns for m in FlightLogReader(path).messages("/control/setpoint")]
        assert len(got) == len(set(got)) and set(got) <= written, (kind, at)
