"""``kill -9`` of ``a3d hil run`` mid-flight: every part of the flight goes within 10 s,
no CURVE secret is left on disk, and the log up to the kill is readable at ``--log``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from a3d.flight_log import FlightLogReader
from hil.scenario.processes import wait_until
from tests.hil.proc_state import alive
from tests.hil.test_flight import ROUTE

pytestmark = pytest.mark.hil


def _children(pid: int) -> list[int]:
    """Every live process whose parent is ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(entry.name))
    return out


def _decisions(log: Path) -> int:
    try:
        return FlightLogReader(log).count("/nav/decision") if log.exists() else 0
    except Exception:  # a chunk half-written at this instant
        return 0


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:200]
    except OSError:
        return "?"


def _files_holding(root: Path, needle: bytes) -> list[Path]:
    found = []
    for path in root.rglob("*"):
        try:
            if path.is_file() and needle in path.read_bytes():
                found.append(path)
        except OSError:
            continue
    return found


def test_a_sigkilled_runner_leaves_no_process_no_secret_and_a_readable_log(
    tmp_path: Path,
) -> None:
    route = tmp_path / "straight.json"
    route.write_text(json.dumps(ROUTE))
    log = tmp_path / "flight.mcap"
    work = tmp_path / "tmp"  # the runner's temporary folders land here (TMPDIR)
    work.mkdir()
    runner = subprocess.Popen(
        [
            *(sys.executable, "-m", "a3d.cli", "hil", "run", "--route", str(route)),
            *("--log", str(log), "--time-limit-s", "120", "--json"),
        ],
        env={**os.environ, "TMPDIR": str(work)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        # Decisions in the log (read as it is written): every part is up, CURVE in use.
        wait_until(lambda: _decisions(log) > 0, 120, "the flight's first decisions")
        children = _children(runner.pid)
        assert len(children) >= 4, children
        runner.send_signal(signal.SIGKILL)
        runner.wait(10)
        deadline = time.monotonic() + 10
        while any(alive(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {c: _cmdline(c) for c in children if alive(c)}
        assert not left, f"parts outlived the killed runner: {left}"
    finally:
        if runner.poll() is None:
            runner.kill()
    assert not _files_holding(work, b"secret-key"), "a CURVE secret was left on disk"
    assert not _files_holding(tmp_path, b"secret-key")
    assert _decisions(log) > 0  # the log up to the kill
