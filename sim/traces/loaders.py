"""Read and write bandwidth traces in the two formats users have.

* **two-column** (the processed HSDPA set, Pensieve's "cooked" format): one sample a
  line, ``time_s throughput_mbit_s``, whitespace separated;
* **six-column** ``report.*.log`` (the original HSDPA dataset of Riiser et al.): ``unix_s
  monotonic_ms lat lon bytes_since_last ms_since_last``. Throughput of a line is
  ``8 * bytes / ms / 1000`` Mbit/s at ``(monotonic_ms - first) / 1000`` s: the same
  cooking that produced the two-column set, so a raw log and its cooked file load alike.

Blank lines and ``#`` comments are skipped. A bad line raises :class:`InputError`
naming the file and the line number.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from a3d.errors import InputError
from sim.traces.trace import BandwidthTrace

# Files in a trace folder that are documentation, not traces.
_NOT_TRACES = ("readme", "license", "licence", "copying", "notice")
_DOC_SUFFIXES = (".md", ".json", ".rst", ".html", ".pdf", ".png")


#: The largest trace file read: days of samples at 10 Hz (the HSDPA logs are ~100 kB).
MAX_TRACE_BYTES = 64 << 20


def _data_lines(path: Path) -> Iterator[tuple[int, list[str]]]:
    try:
        size = path.stat().st_size
        if size > MAX_TRACE_BYTES:  # checked before reading it
            raise InputError(
                f"trace {path}: {size:,} bytes, more than a3d reads ({MAX_TRACE_BYTES:,})"
            )
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text trace file ({exc.reason})") from None
    except OSError as exc:
        raise InputError(f"cannot read trace {path}: {exc.strerror}") from None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if line:
            yield lineno, line.replace(",", " ").split()


def _number(path: Path, lineno: int, column: str, token: str) -> float:
    try:
        v = float(token)
    except ValueError:
        raise InputError(f"{path}:{lineno}: {column} {token!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{path}:{lineno}: {column} is {token}")
    return v


def _parse_two_column(path: Path, lines: list[tuple[int, list[str]]]) -> BandwidthTrace:
    times: list[float] = []
    rates: list[float] = []
    for lineno, cols in lines:
        if len(cols) != 2:
            raise InputError(
                f"{path}:{lineno}: expected 2 columns (time_s throughput_mbit_s), got {len(cols)}"
            )
        t = _number(path, lineno, "time_s", cols[0])
        b = _number(path, lineno, "throughput_mbit_s", cols[1])
        if times and t < times[-1]:
            raise InputError(f"{path}:{lineno}: time {t} s is before the previous {times[-1]} s")
        if b < 0:
            raise InputError(f"{path}:{lineno}: negative throughput {b} Mbit/s")
        times.append(t)
        rates.append(b)
    return BandwidthTrace(path.name, np.asarray(times), np.asarray(rates))


def _parse_report_log(path: Path, lines: list[tuple[int, list[str]]]) -> BandwidthTrace:
    times: list[float] = []
    rates: list[float] = []
    first_ms = math.nan
    last_ms = -math.inf
    for lineno, cols in lines:
        if len(cols) != 6:
            raise InputError(
                f"{path}:{lineno}: expected 6 columns (unix_s monotonic_ms lat lon "
                f"bytes_since_last ms_since_last), got {len(cols)}"
            )
        mono = _number(path, lineno, "monotonic_ms", cols[1])
        nbytes = _number(path, lineno, "bytes_since_last", cols[4])
        ms = _number(path, lineno, "ms_since_last", cols[5])
        if mono < last_ms:
            raise InputError(
                f"{path}:{lineno}: monotonic time {mono:.0f} ms is before the previous "
                f"{last_ms:.0f} ms"
            )
        if nbytes < 0:
            raise InputError(f"{path}:{lineno}: negative byte count {nbytes:.0f}")
        if ms <= 0:
            raise InputError(f"{path}:{lineno}: ms_since_last must be > 0, got {ms:g}")
        if math.isnan(first_ms):
            first_ms = mono
        last_ms = mono
        times.append((mono - first_ms) / 1000.0)
        rates.append(8.0 * nbytes / ms / 1000.0)
    return BandwidthTrace(path.name, np.asarray(times), np.asarray(rates))


def load_trace(path: str | Path) -> BandwidthTrace:
    """Load one trace; the format is told by the column count of its first data line."""
    p = Path(path)
    lines = list(_data_lines(p))
    if not lines:
        raise InputError(f"{p}: no samples (an empty trace)")
    n = len(lines[0][1])
    if n == 2:
        return _parse_two_column(p, lines)
    if n == 6:
        return _parse_report_log(p, lines)
    raise InputError(
        f"{p}:{lines[0][0]}: {n} columns; a trace has 2 (time_s throughput_mbit_s) or 6 "
        "(an HSDPA report.*.log line)"
    )


def is_trace_file(path: Path) -> bool:
    name = path.name.lower()
    return (
        path.is_file()
        and not name.startswith(".")
        and not name.startswith(_NOT_TRACES)
        and not name.endswith(_DOC_SUFFIXES)
    )


def load_trace_dir(directory: str | Path) -> list[BandwidthTrace]:
    """Every trace file in ``directory`` (sorted by name; README/LICENSE and docs skipped)."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(f"trace folder {d} does not exist or is not a folder")
    traces = [load_trace(p) for p in sorted(d.iterdir()) if is_trace_file(p)]
    if not traces:
        raise InputError(f"trace folder {d} holds no trace files")
    return traces


def save_trace(trace: BandwidthTrace, path: str | Path) -> None:
    """Write the two-column format (with a comment header naming the columns)."""
    p = Path(path)
    rows = "\n".join(
        f"{t:.6f}\t{b:.6f}" for t, b in zip(trace.time_s, trace.throughput_mbit_s, strict=True)
    )
    p.write_text(f"# time_s\tthroughput_mbit_s\t({trace.name})\n{rows}\n")
