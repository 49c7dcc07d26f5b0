"""Flight logs: one MCAP file a flight, protobuf on every channel.

Every channel is a registered topic (``a3d.topics``) with its protobuf schema embedded,
so Foxglove and Rerun decode the file without our code. Camera frames go on
``/camera/image`` as ``foxglove.CompressedImage``; the writer adds the Foxglove channels
derived from what is written (poses as transforms, the route as a scene:
``a3d.log_channels``), so every writer of a log gets them the same way.

Times: our messages carry monotonic nanoseconds. MCAP viewers expect wall-clock log
times, so the writer records one (unix, monotonic) pair when it opens the file and logs
each message at ``timestamp_ns + offset``; the offset is in the file's metadata, so a
reader gets the monotonic time back exactly.

Crash safety: a log is written as ``NAME.partial`` and gets its name when it is closed
whole (:mod:`a3d.safe_output`), so a file under the asked-for name is always a complete
log, and an existing one is never replaced unless asked (``overwrite``). Chunks are
closed and the file flushed at least every ``flush_interval_s`` of log time, so a crash
loses at most that much and leaves ``NAME.partial`` readable; a reader stops cleanly at
a truncated tail or at damage and says where (``FlightLogReader.damage``).
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from google.protobuf.message import DecodeError, Message
from mcap.records import Attachment, Channel, Metadata
from mcap.records import Message as McapMessage
from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema

from a3d.errors import ConfigError
from a3d.log_channels import Deriver, timestamp
from a3d.mcap_salvage import Damage, Salvage, salvage
from a3d.safe_output import OutputExists, check_new_output, partial_path, publish
from a3d.topics import TOPICS, topic

log = logging.getLogger(__name__)

FLIGHT_METADATA = "a3d.flight"
#: The flight's verdict, written when the flight has ended (``sim.flight.analysis``):
#: ``outcome``, ``end_reason``, ``completed``, ``distance_m``, ``duration_s``,
#: ``decisions``, ``qon``, ``latency_ms_p50``, ``latency_ms_p95``, ``offload_ratio``,
#: ``fallbacks``, ``epsilon_rad``. ``a3d review`` shows it.
SUMMARY_METADATA = "a3d.summary"
OFFSET_KEY = "monotonic_to_unix_offset_ns"
_MCAP_MAGIC = b"\x89MCAP0\r\n"


class FlightLogWriter:
    """Writes registered topics into one MCAP file. Not thread-safe: one writer thread.

    ``metadata`` (route, policy, seed, versions ...) is stored as the ``a3d.flight``
    metadata record together with the clock offset. ``rates_hz`` overrides a channel's
    ``rate_hz`` metadata (by default the topic's nominal rate), e.g. with the rate
    measured when a whole flight is rewritten.

    The file is written as ``writing`` (default ``PATH.partial``) and moved to ``path``
    by :meth:`close`; an existing ``path`` (or leftover ``PATH.partial``) is an error
    unless ``overwrite``.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        metadata: Mapping[str, str] | None = None,
        chunk_size: int = 256 * 1024,
        flush_interval_s: float = 1.0,
        monotonic_ns: int | None = None,
        unix_ns: int | None = None,
        rates_hz: Mapping[str, float] | None = None,
        overwrite: bool = False,
        writing: str | Path | None = None,
    ) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.writing = Path(writing) if writing is not None else partial_path(self.path)
        check_new_output(self.path, "flight log", overwrite=overwrite, live=writing is None)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # "xb" unless overwrite: two writers never share a file
            mode = "wb" if overwrite else "xb"
            self._file: IO[bytes] = open(self.writing, mode)  # noqa: SIM115 - closed in close()
        except FileExistsError:
            raise OutputExists(
                f"flight log {self.writing} is being written by another writer"
            ) from None
        except OSError as exc:
            raise ConfigError(f"cannot create flight log {self.path}: {exc.strerror}") from None
        mono = time.monotonic_ns() if monotonic_ns is None else monotonic_ns
        unix = time.time_ns() if unix_ns is None else unix_ns
        self.offset_ns = unix - mono
        # mcap's writer is untyped: hold it as Any rather than sprinkle ignores.
        self._writer: Any = McapWriter(
            self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile="", library="a3d")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._flush_interval_ns = round(flush_interval_s * 1e9)
        self._last_flush_ns = mono
        self._closed = False
        meta = dict(metadata or {})
        meta[OFFSET_KEY] = str(self.offset_ns)
        self._writer.add_metadata(FLIGHT_METADATA, meta)
        self._flight_metadata = meta
        self._rates_hz = dict(rates_hz or {})
        self._deriver = Deriver(meta)
        self.messages_written = 0

    def _channel(self, topic_name: str, msg: Message) -> int:
        t = topic(topic_name)
        if not isinstance(msg, t.msg_type):
            raise TypeError(f"{topic_name} carries {t.schema_name}, not {type(msg).__name__}")
        ch = self._channels.get(topic_name)
        if ch is not None:
            return ch
        name = t.schema_name
        schema_id = self._schemas.get(name)
        if schema_id is None:
            schema_id = register_schema(self._writer, t.msg_type)
            self._schemas[name] = schema_id
        ch = self._writer.register_channel(
            topic=topic_name,
            message_encoding=MessageEncoding.Protobuf,
            schema_id=schema_id,
            metadata={"rate_hz": _rate_text(self._rates_hz.get(topic_name, t.rate_hz))},
        )
        self._channels[topic_name] = ch
        return ch

    def write(self, topic_name: str, msg: Message, time_ns: int | None = None) -> None:
        """Log ``msg`` on ``topic_name`` at monotonic ``time_ns`` (default: its timestamp)."""
        if self._closed:
            raise ValueError(f"flight log {self.path} is closed")
        ch = self._channel(topic_name, msg)
        if time_ns is None:
            time_ns = _message_time_ns(msg)
        self._add(topic_name, ch, msg, time_ns)
        for derived, dmsg in self._deriver.from_message(topic_name, msg, time_ns + self.offset_ns):
            self._add(derived, self._channel(derived, dmsg), dmsg, time_ns)

    def _add(self, topic_name: str, ch: int, msg: Message, time_ns: int) -> None:
        seq = self._sequence.get(topic_name, 0)
        self._sequence[topic_name] = seq + 1
        log_time = max(0, time_ns + self.offset_ns)
        self._writer.add_message(
            channel_id=ch,
            log_time=log_time,
            publish_time=log_time,
            data=msg.SerializeToString(),
            sequence=seq,
        )
        self.messages_written += 1
        if time_ns - self._last_flush_ns >= self._flush_interval_ns:
            self.flush()
            self._last_flush_ns = time_ns

    def write_image(
        self, capture_time_ns: int, data: bytes, fmt: str = "jpeg", frame_id: str = "camera"
    ) -> None:
        """Log an encoded camera image (jpeg or png) as ``foxglove.CompressedImage``."""
        img = CompressedImage(
            data=data,
            format=fmt,
            frame_id=frame_id,
            timestamp=timestamp(capture_time_ns + self.offset_ns),
        )
        self.write("/camera/image", img, capture_time_ns)

    def write_frame(self, capture_time_ns: int, image: Any, fmt: str = "png") -> None:
        """Log a raw grayscale/BGR frame, encoded here (png: lossless, exact replay)."""
        if fmt not in ("png", "jpeg"):
            raise ValueError(f"frame format must be png or jpeg, not {fmt!r}")
        self.write_image(*_encode(capture_time_ns, image, fmt))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A metadata record (e.g. statistics known only at the end of the flight)."""
        self._writer.add_metadata(name, dict(data))

    def add_flight_metadata(self, data: Mapping[str, str]) -> None:
        """More of the flight's own record (``a3d.flight``), e.g. when a part was killed:
        written again whole, and a reader keeps the last one."""
        self._flight_metadata = {**self._flight_metadata, **data}
        self._writer.add_metadata(FLIGHT_METADATA, self._flight_metadata)

    def attach(self, name: str, media_type: str, data: bytes, time_ns: int = 0) -> None:
        """Attach a file (e.g. the route flown) to the log."""
        t = max(0, time_ns + self.offset_ns)
        self._writer.add_attachment(
            create_time=t, log_time=t, name=name, media_type=media_type, data=data
        )
        for derived, dmsg in self._deriver.from_attachment(name, data, t):
            self._add(derived, self._channel(derived, dmsg), dmsg, time_ns)

    def flush(self) -> None:
        """Close the open chunk and push everything to the OS."""
        self._writer.flush()

    def close(self) -> None:
        """Finish the file and give it its name (a failure leaves ``writing`` as it is)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
        publish(self.writing, self.path, overwrite=self.overwrite)


def _rate_text(rate_hz: float) -> str:
    return f"{rate_hz:.3g}"


def _message_time_ns(msg: Message) -> int:
    if isinstance(msg, CompressedImage):
        return msg.timestamp.seconds * 1_000_000_000 + msg.timestamp.nanos
    t = getattr(msg, "timestamp_ns", None)
    if not isinstance(t, int):
        raise TypeError(f"{type(msg).__name__} has no timestamp_ns: pass time_ns")
    return t


class BackgroundFlightLog:
    """A :class:`FlightLogWriter` on its own thread, so disk and compression never block
    the caller (the decision loop). ``write`` only enqueues; nothing is dropped: a full
    queue makes the caller wait, which is better than a log with holes.
    """

    _STOP = object()

    def __init__(self, writer: FlightLogWriter, max_queue: int = 10_000) -> None:
        self.writer = writer
        self.path = writer.path
        self.offset_ns = writer.offset_ns
        self._q: queue.Queue[Any] = queue.Queue(maxsize=max_queue)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="flight-log", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is self._STOP:
                break
            if self._error is not None:
                continue  # keep draining so producers never block on a dead writer
            kind, args = item
            try:
                if kind == "msg":
                    self.writer.write(*args)
                elif kind == "img":
                    self.writer.write_image(*args)
                elif kind == "raw":
                    self.writer.write_image(*_encode(*args))
                elif kind == "att":
                    self.writer.attach(*args)
                elif kind == "meta":
                    self.writer.add_metadata(*args)
            except BaseException as exc:  # surfaced to the caller on the next call
                self._error = exc
                log.error("flight log %s: writing failed: %s", self.path, exc)

    def _put(self, item: Any) -> None:
        if self._error is not None:
            raise RuntimeError(f"flight log {self.path} failed: {self._error}") from self._error
        self._q.put(item)

    def write(self, topic_name: str, msg: Message, time_ns: int | None = None) -> None:
        self._put(("msg", (topic_name, msg, time_ns)))

    def write_image(
        self, capture_time_ns: int, data: bytes, fmt: str = "jpeg", frame_id: str = "camera"
    ) -> None:
        self._put(("img", (capture_time_ns, data, fmt, frame_id)))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._put(("meta", (name, dict(data))))

    def write_frame(self, capture_time_ns: int, image: Any, fmt: str = "png") -> None:
        """Log a raw grayscale/BGR frame; encoding (png or jpeg) happens on the log's
        thread, off the caller's loop. The caller must not modify ``image`` afterwards."""
        if fmt not in ("png", "jpeg"):
            raise ValueError(f"frame format must be png or jpeg, not {fmt!r}")
        self._put(("raw", (capture_time_ns, image, fmt)))

    def attach(self, name: str, media_type: str, data: bytes, time_ns: int = 0) -> None:
        self._put(("att", (name, media_type, data, time_ns)))

    def close(self, timeout_s: float = 30.0) -> None:
        self._q.put(self._STOP)
        self._thread.join(timeout_s)
        self.writer.close()
        if self._error is not None:
            raise RuntimeError(f"flight log {self.path} failed: {self._error}") from self._error


def _encode(capture_time_ns: int, image: Any, fmt: str) -> tuple[int, bytes, str]:
    import cv2

    if fmt == "png":  # fastest zlib level: a frame in ~2 ms, losslessly
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    if not ok:
        raise ValueError(f"cannot encode a frame of shape {getattr(image, 'shape', '?')}")
    return capture_time_ns, buf.tobytes(), fmt


@dataclass(frozen=True)
class LogRecord:
    topic: str
    time_ns: int  # monotonic, as the message was stamped when written
    msg: Message


def describe_damage(found: Salvage) -> str:
    """One line: where a log is damaged or cut (byte offset, flight time), what was
    skipped, and that the rest is read."""
    times = [t for _, t in found.message_times]
    times += [d.start_ns for d in found.damage if d.start_ns is not None]
    t0 = min(times, default=0)  # the log's first time, read or lost

    def at(ns: int) -> str:
        return f"{(ns - t0) / 1e9:.1f}"

    if not found.damage:  # every record whole, but no data section end: still written?
        return "ends without its closing records (cut short?); reading all of it"
    first = found.damage[0]
    if first.start_ns is not None and first.end_ns is not None:
        when = f"t = {at(first.start_ns)}-{at(first.end_ns)} s"
    else:
        last = found.last_time_before(first.offset)
        when = f"after t = {at(last)} s" if last is not None else "before the first message"
    if first.cut and len(found.damage) == 1:
        return (
            f"ends early at byte {first.offset:,} ({when}): cut off ({first.cause}), "
            "as a crash leaves a log; reading what is complete"
        )
    skipped = sum(d.length for d in found.damage)
    more = f" and {len(found.damage) - 1} more places" if len(found.damage) > 1 else ""
    return (
        f"damaged at byte {first.offset:,} ({when}): {first.cause}{more}; "
        f"{skipped:,} bytes skipped, reading what is readable"
    )


def check_mcap(path: str | Path) -> Path:
    """``path`` if it is a readable MCAP file; ConfigError naming the problem if not."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(len(_MCAP_MAGIC))
    except OSError as exc:
        raise ConfigError(f"cannot read flight log {p}: {exc.strerror}") from None
    if head != _MCAP_MAGIC:
        raise ConfigError(f"{p} is not an MCAP file (bad magic bytes)")
    return p


class FlightLogReader:
    """Reads a flight log written by :class:`FlightLogWriter`, also a truncated one.

    Messages on registered topics are decoded with our own message classes; channels of
    unknown topics are counted and skipped.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = check_mcap(path)
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.truncated = False  # damaged, or cut short (a crash): read what is whole
        self.damage: list[Damage] = []
        self.damage_note = ""  # where it is damaged or cut, in one line (when truncated)
        self.skipped: dict[str, int] = {}
        self._records: list[LogRecord] | None = None
        self._load()

    @property
    def offset_ns(self) -> int:
        self._load()
        return int(self.metadata.get(FLIGHT_METADATA, {}).get(OFFSET_KEY, "0"))

    def _load(self) -> list[LogRecord]:
        if self._records is not None:
            return self._records
        records: list[LogRecord] = []
        channels: dict[int, Channel] = {}
        raw: list[tuple[str, int, bytes]] = []
        try:
            found = salvage(self.path.read_bytes())
        except OSError as exc:
            raise ConfigError(f"cannot read flight log {self.path}: {exc.strerror}") from None
        for rec in [*found.summary, *found.records]:  # every channel before its messages
            if isinstance(rec, Channel):
                channels[rec.id] = rec
        for rec in found.records:
            if isinstance(rec, McapMessage):
                ch = channels.get(rec.channel_id)
                if ch is not None:
                    raw.append((ch.topic, rec.log_time, rec.data))
            elif isinstance(rec, Metadata):
                self.metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                self.attachments[rec.name] = bytes(rec.data)
        self.damage = found.damage
        self.truncated = bool(found.damage) or not found.complete
        if self.truncated:
            self.damage_note = describe_damage(found)
            log.warning("%s: %s", self.path, self.damage_note)
        offset = int(self.metadata.get(FLIGHT_METADATA, {}).get(OFFSET_KEY, "0"))
        for topic_name, log_time, data in raw:
            t = TOPICS.get(topic_name)
            if t is None:
                self.skipped[topic_name] = self.skipped.get(topic_name, 0) + 1
                continue
            msg = t.msg_type()
            try:
                msg.ParseFromString(data)
            except DecodeError:
                self.skipped[topic_name] = self.skipped.get(topic_name, 0) + 1
                continue
            records.append(LogRecord(topic_name, log_time - offset, msg))
        records.sort(key=lambda r: r.time_ns)
        self._records = records
        return records

    def messages(self, *topics: str) -> Iterator[LogRecord]:
        """Decoded records in time order, of the given topics (default: all)."""
        wanted = set(topics)
        for r in self._load():
            if not wanted or r.topic in wanted:
                yield r

    def count(self, topic_name: str) -> int:
        return sum(1 for r in self._load() if r.topic == topic_name)

    def flight_metadata(self) -> dict[str, str]:
        self._load()
        return self.metadata.get(FLIGHT_METADATA, {})
