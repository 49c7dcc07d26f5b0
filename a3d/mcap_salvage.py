"""Reading an MCAP file that may be damaged, as MCAP's own recovery (``mcap recover``)
does: record by record, so damage costs only the records it hit.

* a chunk whose checksum or compression fails is skipped, and reading goes on after it
  (its header still says which log times it held);
* a record that cannot be read at all (a zeroed or flipped header) is skipped up to the
  next record that reads whole and proves it: a chunk whose checksum holds, an
  attachment whose checksum holds, a metadata record that parses to its exact length;
* a record running past the end of the file with nothing whole after it is a cut tail
  (a crash, or a copy still being written): the reading ends there.

Each skipped stretch is a :class:`Damage` (byte offset, length, cause, log times). The
data section's checksum is checked too, so damage outside every chunk (a metadata
record) is reported, if not placed. Pure: works on the file's bytes.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    McapRecord,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
_HEAD = 9  # opcode (1 byte) and length (8)
_MAX_UNCOMPRESSED = 1 << 31  # bigger than any chunk our writer makes (256 KiB)
_CHUNK_COMPRESSIONS = ("", "zstd", "lz4")


@dataclass(frozen=True)
class Damage:
    """A stretch of the file that could not be read."""

    offset: int  # byte offset of its first byte
    length: int  # bytes skipped (to the next whole record, or to the end)
    cause: str
    cut: bool = False  # the file ends there: a cut tail, nothing whole after it
    # log times it held (ns), when a chunk's header says so
    start_ns: int | None = None
    end_ns: int | None = None


@dataclass
class Salvage:
    records: list[McapRecord] = field(default_factory=list)
    damage: list[Damage] = field(default_factory=list)
    complete: bool = False  # the data section's end was reached
    summary: list[McapRecord] = field(default_factory=list)  # its schemas and channels

    # (byte offset of the record it came in, log time ns) of every message read
    message_times: list[tuple[int, int]] = field(default_factory=list)

    def last_time_before(self, offset: int) -> int | None:
        """Log time of the last message read from before byte ``offset``."""
        return max((t for at, t in self.message_times if at < offset), default=None)


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(BytesIO(body))


def _chunk_records(body: bytes) -> tuple[Chunk, list[McapRecord]]:
    """A chunk's records; raises on a bad checksum, bad compression or a bad record."""
    chunk = Chunk.read(_stream(body))
    if chunk.compression not in _CHUNK_COMPRESSIONS:
        raise ValueError(f"unknown compression {chunk.compression[:20]!r}")
    if not 0 <= chunk.uncompressed_size <= _MAX_UNCOMPRESSED:
        raise ValueError(f"implausible size {chunk.uncompressed_size}")
    return chunk, breakup_chunk(chunk, validate_crc=True)


def _whole(buf: bytes, pos: int) -> bool:
    """Whether a record that proves itself whole starts at ``pos``."""
    if pos + _HEAD > len(buf):
        return False
    opcode = buf[pos]
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    end = pos + _HEAD + length
    if end > len(buf) or length < 4:
        return False
    body = bytes(buf[pos + _HEAD : end])
    try:
        if opcode == Opcode.CHUNK:
            _chunk, _records = _chunk_records(body)
            return True
        if opcode == Opcode.ATTACHMENT:
            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
            return crc != 0 and zlib.crc32(body[:-4]) == crc
        if opcode == Opcode.METADATA:
            s = _stream(body)
            md = Metadata.read(s)
            return s.count == length and bool(md.name) and md.name.isprintable()
    except Exception:  # any failure means "not a whole record here"
        return False
    return False


def _next_whole(buf: bytes, start: int) -> int | None:
    """Offset of the next record at or after ``start`` that proves itself whole."""
    wanted = [bytes([Opcode.CHUNK]), bytes([Opcode.ATTACHMENT]), bytes([Opcode.METADATA])]
    at = {w: buf.find(w, start) for w in wanted}  # bytes.find: no Python loop per byte
    while True:
        live = [p for p in at.values() if p >= 0]
        if not live:
            return None
        pos = min(live)
        if _whole(buf, pos):
            return pos
        w = bytes([buf[pos]])
        at[w] = buf.find(w, pos + 1)


def salvage(buf: bytes) -> Salvage:
    """Every record readable in ``buf`` (an MCAP file's bytes, magic checked by the
    caller), in file order, chunks broken up, and where it was damaged."""
    out = Salvage()
    pos = len(MAGIC)
    n = len(buf)
    while pos < n:
        if pos + _HEAD > n:
            out.damage.append(Damage(pos, n - pos, "the file ends inside a record", cut=True))
            break
        opcode = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        end = pos + _HEAD + length
        problem = ""
        if end > n:
            problem = "a record runs past the end of the file"
        elif opcode not in Opcode.__members__.values():
            problem = f"no record type 0x{opcode:02x}"
        if not problem:
            body = bytes(buf[pos + _HEAD : end])
            try:
                problem = _read(out, opcode, body, pos, length)
            except Exception as exc:  # a damaged record, whatever broke
                problem = f"unreadable {_name(opcode)} ({type(exc).__name__}: {exc})"[:200]
            if problem == "end":
                out.complete = True
                if opcode == Opcode.DATA_END:
                    _check_data_crc(out, buf, pos, body)
                    _summary_channels(out, buf, end)
                break
            if problem and _record_starts(buf, end):  # its length held: skip just it
                out.damage.append(_damage(pos, end - pos, problem, opcode, body))
                pos = end
                continue
        if problem:
            resume = _next_whole(buf, pos + 1)
            if resume is None:
                out.damage.append(Damage(pos, n - pos, problem, cut=True))
                break
            out.damage.append(Damage(pos, resume - pos, problem))
            pos = resume
            continue
        pos = end
    return out


def _name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"record 0x{opcode:02x}"


def _read(out: Salvage, opcode: int, body: bytes, pos: int, length: int) -> str:
    """Add the record to ``out``; "" when read, "end" at the data section's end, else
    what is wrong ("chunk ..." for a chunk whose header read)."""
    if opcode == Opcode.CHUNK:
        try:
            Chunk.read(_stream(body))
        except Exception as exc:
            return f"unreadable chunk header ({type(exc).__name__})"
        try:
            _chunk, records = _chunk_records(body)
        except Exception as exc:  # zstd, crc, struct ...
            text = str(exc).split("\n")[0][:120]
            cause = "its checksum fails" if "crc" in text.lower() else text
            return f"chunk unreadable: {cause}"
        for r in records:
            if isinstance(r, Message):
                out.message_times.append((pos, r.log_time))
        out.records.extend(records)
        return ""
    s = _stream(body)
    record: McapRecord
    if opcode == Opcode.MESSAGE:
        message = Message.read(s, length)
        out.message_times.append((pos, message.log_time))
        record = message
    elif opcode == Opcode.SCHEMA:
        record = Schema.read(s)
    elif opcode == Opcode.CHANNEL:
        record = Channel.read(s)
    elif opcode == Opcode.METADATA:
        record = Metadata.read(s)
    elif opcode == Opcode.ATTACHMENT:
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc != 0 and zlib.crc32(body[:-4]) != crc:
            return "attachment unreadable: its checksum fails"
        record = Attachment.read(s)
    elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
        return "end"
    else:  # indexes, statistics, header: nothing a reader of ours needs
        return ""
    out.records.append(record)
    return ""


def _record_starts(buf: bytes, pos: int) -> bool:
    """Whether ``pos`` is the end of the file or the start of a plausible record (a
    known type that fits): then the record before it had its true length."""
    if pos == len(buf):
        return True
    if pos + _HEAD > len(buf) or buf[pos] not in Opcode.__members__.values():
        return False
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    return pos + _HEAD + length <= len(buf)


def _damage(pos: int, length: int, cause: str, opcode: int, body: bytes) -> Damage:
    """A record skipped whole; a chunk's header says which log times it held."""
    if opcode == Opcode.CHUNK:
        try:
            chunk = Chunk.read(_stream(body))
        except Exception:  # its header is damaged too
            return Damage(pos, length, cause)
        return Damage(pos, length, cause, start_ns=chunk.message_start_time,
                      end_ns=chunk.message_end_time)  # fmt: skip
    return Damage(pos, length, cause)


def _summary_channels(out: Salvage, buf: bytes, pos: int) -> None:
    """The summary section repeats every schema and channel: a channel whose first
    chunk was lost is known from there (best effort: damage here costs nothing else)."""
    n = len(buf)
    while pos + _HEAD <= n:
        opcode = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        end = pos + _HEAD + length
        if end > n or opcode == Opcode.FOOTER:
            return
        try:
            if opcode == Opcode.CHANNEL:
                out.summary.append(Channel.read(_stream(bytes(buf[pos + _HEAD : end]))))
            elif opcode == Opcode.SCHEMA:
                out.summary.append(Schema.read(_stream(bytes(buf[pos + _HEAD : end]))))
        except Exception:  # a damaged summary record: the data section had it anyway
            pass
        pos = end


def _check_data_crc(out: Salvage, buf: bytes, pos: int, body: bytes) -> None:
    """Damage outside every chunk shows only in the data section's checksum."""
    crc = DataEnd.read(_stream(body)).data_section_crc
    if crc != 0 and not out.damage and zlib.crc32(buf[:pos]) != crc:
        out.damage.append(
            Damage(len(MAGIC), 0, "the data section's checksum fails outside every chunk")
        )


__all__ = ["Damage", "Salvage", "salvage"]
