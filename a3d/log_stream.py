"""One pass over a flight log in file order, decoding only the topics asked for.

:class:`a3d.flight_log.FlightLogReader` holds a whole log in memory, sorted by time: right
for reviewing a flight, wrong for a five-minute log of camera frames (hundreds of MB).
:class:`LogStream` reads the file once, record by record, and yields the messages of the
wanted topics as they come: in the order they were written, which is time order give or
take the little a writer's queue reorders (a frame is stamped with its capture time and
written after it). Consumers that pair topics by time keep a short window (see
:mod:`train.nav.log_labels`).

Times are the writer's monotonic nanoseconds: the clock offset is in the ``a3d.flight``
metadata record, which :class:`~a3d.flight_log.FlightLogWriter` writes before any message.
A truncated log (a crash) ends the stream where the last whole record ends and sets
``truncated``.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from pathlib import Path

from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Metadata
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader

from a3d.errors import ConfigError
from a3d.flight_log import FLIGHT_METADATA, OFFSET_KEY, LogRecord, check_mcap
from a3d.topics import TOPICS

log = logging.getLogger(__name__)


class LogStream:
    """A flight log read once, front to back (see the module doc).

    ``metadata`` fills in as the stream passes the metadata records (the flight's is at
    the front, the summary at the end); ``counts`` says how many messages of each wanted
    topic were decoded, ``undecodable`` how many could not be.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = check_mcap(path)
        self.metadata: dict[str, dict[str, str]] = {}
        self.truncated = False
        self.counts: dict[str, int] = {}
        self.undecodable = 0
        self.first_time_ns: int | None = None  # of the first message of any topic

    def topics(self) -> set[str]:
        """The topics the log has channels for: from its summary section, or (a truncated
        log has none) from a pass over its records that decodes nothing."""
        with open(self.path, "rb") as f:
            try:
                summary = make_reader(f).get_summary()
            except (McapError, EOFError, ValueError, OSError, struct.error):
                summary = None
            if summary is not None:
                return {c.topic for c in summary.channels.values()}
            f.seek(0)
            found: set[str] = set()
            try:
                for rec in StreamReader(f, validate_crcs=False).records:
                    if isinstance(rec, Channel):
                        found.add(rec.topic)
            except (McapError, EOFError, ValueError, OSError, struct.error):
                pass
            return found

    @property
    def offset_ns(self) -> int:
        return int(self.metadata.get(FLIGHT_METADATA, {}).get(OFFSET_KEY, "0"))

    def records(self, *topics: str) -> Iterator[LogRecord]:
        """The decoded messages of ``topics`` (all registered topics if none), in file order."""
        wanted = set(topics) or set(TOPICS)
        unknown = wanted - set(TOPICS)
        if unknown:
            raise ConfigError(f"unknown topic(s) {sorted(unknown)}")
        channels: dict[int, str] = {}
        with open(self.path, "rb") as f:
            try:
                for rec in StreamReader(f, validate_crcs=True).records:
                    if isinstance(rec, Channel):
                        channels[rec.id] = rec.topic
                    elif isinstance(rec, Metadata):
                        self.metadata[rec.name] = dict(rec.metadata)
                    elif isinstance(rec, McapMessage):
                        if self.first_time_ns is None:
                            self.first_time_ns = rec.log_time - self.offset_ns
                        name = channels.get(rec.channel_id)
                        if name is None or name not in wanted:
                            continue
                        msg = TOPICS[name].msg_type()
                        try:
                            msg.ParseFromString(rec.data)
                        except DecodeError:
                            self.undecodable += 1
                            continue
                        self.counts[name] = self.counts.get(name, 0) + 1
                        yield LogRecord(name, rec.log_time - self.offset_ns, msg)
            except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
                self.truncated = True
                log.warning("%s: log ends early (%s); reading what is complete", self.path, exc)
