"""A study's results directory, a small database: one JSON line per flight, appended as
flights end, by one run at a time.

Layout of ``--out DIR`` (one directory per study, as Ray Tune's experiment directory):

* ``study.json``: whose folder this is, the study and its grid (:class:`FolderIdentity`);
  a run of another study, or of the same study with other fixed settings, is refused;
* ``rows.jsonl``: one row per finished or failed flight, keyed by the flight's key; a
  later row for the same key replaces an earlier one (a failed flight flown again);
* ``logs/KEY.mcap``: each flight's log (``KEY-dN.mcap`` per drone of a multi-drone flight);
* ``summary.json``, ``summary.csv``, ``STUDY.png``, ``report.md``: written at the end;
* ``study.lock``: held (``flock``) by the run writing the folder, with its pid in it;
  a second run on the folder is refused, naming that pid. The kernel drops the lock
  when its process ends, however it ends.

Each row is one ``write`` of its line, synced before the next flight is counted, so a
study killed at any moment loses at most the flights in the air. A line cut short by a
kill mid-write is found when the folder is next opened: a whole row that only lacks its
newline gets one; anything else is kept aside in ``rows.jsonl.torn`` and cut off, so
the next row starts on a line of its own. A line that is not a valid row (a hand edit)
is reported by its line number and its flight flown again, never a traceback.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.safe_output import write_atomic

log = logging.getLogger(__name__)

ROWS_FILE = "rows.jsonl"
LOG_DIR = "logs"
STUDY_JSON = "study.json"
LOCK_FILE = "study.lock"
TORN_SUFFIX = ".torn"
# What a finished flight's summary must hold for the study's summary and report.
SUMMARY_FIELDS = ("completed", "distance_m", "qon", "latency_ms_p50", "offload_ratio", "log_path")
DRONE_FIELDS = ("drone_id", "trace", *SUMMARY_FIELDS)


class StoreBusy(ConfigError):
    """Another run holds the results folder."""


class FolderMismatch(ConfigError):
    """The results folder belongs to another study or grid."""


def row_problem(row: Any) -> str | None:
    """Why ``row`` is not a usable study row (None: it is)."""
    if not isinstance(row, dict):
        return "not a JSON object"
    if not isinstance(row.get("key"), str) or not row["key"]:
        return "no key"
    status = row.get("status")
    if status not in ("ok", "failed"):
        return f"status {status!r} is neither 'ok' nor 'failed'"
    if status == "failed":
        return None
    summary = row.get("summary")
    if not isinstance(summary, dict):
        return "an 'ok' row without a summary"
    drones = summary.get("drones") or []
    if not isinstance(drones, list):
        return "summary.drones is not a list"
    for where, obj, names in [("summary", summary, SUMMARY_FIELDS)] + [
        (f"summary.drones[{i}]", d, DRONE_FIELDS) for i, d in enumerate(drones)
    ]:
        if not isinstance(obj, dict):
            return f"{where} is not an object"
        missing = [n for n in names if n not in obj]
        if missing:
            return f"{where} has no {', '.join(missing)}"
        bad = [n for n in names if n not in ("drone_id", "trace", "log_path", "completed")
               and obj[n] is not None and not isinstance(obj[n], int | float)]  # fmt: skip
        if bad:
            return f"{where}.{bad[0]} is not a number"
    return None


@dataclass(frozen=True)
class FolderIdentity:
    """What a results folder holds: one study, one grid. ``grid``: the settings every
    flight of the study shares (a grid grows along its axes: routes, policies, swept
    values, traces, seeds; any other setting is another grid)."""

    study: str
    grid: Mapping[str, Any] = field(default_factory=dict)

    def difference(self, other: FolderIdentity) -> str | None:
        """What ``other`` (the folder's) has that this run has not, in words."""
        if self.study != other.study:
            return f"holds the {other.study} study's flights, not the {self.study} study's"
        keys = sorted(set(self.grid) | set(other.grid))
        diff = [k for k in keys if self.grid.get(k) != other.grid.get(k)]
        if not diff:
            return None
        said = ", ".join(
            f"{k}={json.dumps(other.grid.get(k))} there, {json.dumps(self.grid.get(k))} now"
            for k in diff[:3]
        )
        more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
        return f"holds another grid of the {self.study} study ({said}{more})"


@dataclass
class _Lines:
    rows: dict[str, dict[str, Any]]
    torn_at: int | None  # byte offset of a last line without its newline
    torn: bytes
    torn_row_ok: bool  # the torn line is a whole row that lacks only its newline


class ResultStore:
    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.rows_path = out_dir / ROWS_FILE
        self.log_dir = out_dir / LOG_DIR
        self.lock_path = out_dir / LOCK_FILE
        self._lock_fd: int | None = None

    def prepare(self) -> None:
        try:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot make the study directory {self.out_dir}: {exc}") from None

    def log_path(self, key: str) -> Path:
        return self.log_dir / f"{key}.mcap"

    # -- one run at a time ---------------------------------------------------------------
    @contextlib.contextmanager
    def opened(
        self, identity: FolderIdentity, info: Mapping[str, Any] | None = None
    ) -> Iterator[ResultStore]:
        """The folder, locked for this run, checked to be ``identity``'s (a new or empty
        folder becomes it: ``study.json`` with ``info``), its torn tail repaired."""
        self._check_folder(identity)
        self.prepare()
        self._lock()
        try:
            self._check_identity(identity, info or {})
            self._repair_tail()
            yield self
        finally:
            self._unlock()

    def _check_folder(self, identity: FolderIdentity) -> None:
        if self.out_dir.is_file():
            raise ConfigError(f"--out {self.out_dir} is a file, not a results folder")
        if not self.out_dir.is_dir() or (self.out_dir / STUDY_JSON).exists():
            return
        mine = {ROWS_FILE, LOG_DIR, LOCK_FILE}
        others = sorted(p.name for p in self.out_dir.iterdir() if p.name not in mine)
        if others:
            raise FolderMismatch(
                f"--out {self.out_dir} is not a study's results folder (no {STUDY_JSON}; it "
                f"holds {', '.join(others[:3])}{' ...' if len(others) > 3 else ''}): give a "
                f"new or empty folder for the {identity.study} study"
            )

    def _lock(self) -> None:
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").split()
            os.close(fd)
            who = f"pid {holder[0]}" if holder else "another process"
            raise StoreBusy(
                f"--out {self.out_dir} is being written by another study run ({who}); "
                "wait for it to end, or give another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {os.uname().nodename}\n".encode(), 0)
        self._lock_fd = fd

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._lock_fd, 0)
            os.close(self._lock_fd)  # closing the descriptor drops the flock
            self._lock_fd = None

    def _check_identity(self, identity: FolderIdentity, info: Mapping[str, Any]) -> None:
        path = self.out_dir / STUDY_JSON
        if path.exists():
            try:
                held = json.loads(path.read_text(encoding="utf-8"))
                if not isinstance(held, dict):
                    raise ValueError("not an object")
                theirs = FolderIdentity(str(held["study"]), held.get("grid", identity.grid))
            except (OSError, ValueError, KeyError, UnicodeDecodeError) as exc:
                raise FolderMismatch(f"{path}: not a study's description ({exc})") from None
            diff = identity.difference(theirs)
            if diff is not None:
                raise FolderMismatch(
                    f"--out {self.out_dir} {diff}: give another --out for this run"
                )
        record = {"study": identity.study, "grid": dict(identity.grid), **info}
        write_atomic(path, json.dumps(record, indent=1, sort_keys=True) + "\n")

    # -- rows ------------------------------------------------------------------------------
    def _read(self) -> _Lines:
        rows: dict[str, dict[str, Any]] = {}
        try:
            data = self.rows_path.read_bytes()
        except FileNotFoundError:
            return _Lines(rows, None, b"", False)
        lines = data.split(b"\n")
        tail = lines.pop()  # b"" when the file ends with its newline
        torn_at = len(data) - len(tail) if tail else None
        torn_ok = False
        for lineno, raw in enumerate([*lines, tail] if tail else lines, 1):
            if not raw.strip():
                continue
            is_tail = bool(tail) and lineno == len(lines) + 1
            try:
                row = json.loads(raw)
            except (json.JSONDecodeError, UnicodeDecodeError):
                what = "cut short (a kill mid-write?)" if is_tail else "not JSON"
                log.warning("%s:%d: %s, skipped", self.rows_path, lineno, what)
                continue
            problem = row_problem(row)
            if problem is not None:
                log.warning(
                    "%s:%d: not a study row (%s), skipped: its flight is flown again",
                    self.rows_path,
                    lineno,
                    problem,
                )
                continue
            torn_ok = torn_ok or is_tail
            rows[row["key"]] = row
        return _Lines(rows, torn_at, tail, torn_ok)

    def load(self) -> dict[str, dict[str, Any]]:
        """Every flight's latest valid row by key (none yet: empty)."""
        return self._read().rows

    def _repair_tail(self) -> None:
        """Give the last line its newline, or keep it aside and cut it off (under the
        lock, before the first append)."""
        lines = self._read()
        if lines.torn_at is None:
            return
        if lines.torn_row_ok:
            self._write_line(b"\n")
            return
        torn = self.rows_path.with_name(self.rows_path.name + TORN_SUFFIX)
        with open(torn, "ab") as f:
            f.write(lines.torn + b"\n")
            f.flush()
            os.fsync(f.fileno())
        with open(self.rows_path, "r+b") as f:
            f.truncate(lines.torn_at)
            os.fsync(f.fileno())
        log.warning(
            "%s: its last line was cut short (a kill mid-write?); kept in %s, cut off",
            self.rows_path,
            torn,
        )

    def _write_line(self, data: bytes) -> None:
        fd = os.open(self.rows_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            view = memoryview(data)
            while view:  # one write in practice; a short write goes on where it stopped
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)

    def append(self, row: dict[str, Any]) -> None:
        """Add ``row`` as one line, synced to disk before this returns."""
        problem = row_problem(row)
        if problem is not None:
            raise ValueError(f"not a study row: {problem}")
        line = json.dumps(row, sort_keys=True, allow_nan=False) + "\n"
        self._write_line(line.encode())
