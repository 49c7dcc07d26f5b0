"""The flight's process group: crash detection, graceful then forced stop, no orphans."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.scenario.processes import ProcessFailed, ProcessGroup, free_port, wait_until
from tests.hil.proc_state import alive

PY = sys.executable


def test_a_crashed_critical_child_fails_the_flight_with_its_output(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path) as g:
        g.start("steady", [PY, "-c", "import time; time.sleep(60)"])
        g.start("crasher", [PY, "-c", "print('edge: cannot bind'); raise SystemExit(3)"])
        said = r"crasher exited with code 3: edge: cannot bind \(its output: "  # one line
        with pytest.raises(ProcessFailed, match=said):
            wait_until(lambda: False, 10, "the crash", g)


def test_stop_all_escalates_to_sigkill(tmp_path: Path) -> None:
    stubborn = (
        "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
        "print('ready', flush=True); time.sleep(60)"
    )
    g = ProcessGroup(tmp_path)
    c = g.start("stubborn", [PY, "-c", stubborn])
    wait_until(lambda: "ready" in c.tail(), 10, "the child to start")
    codes = g.stop_all(grace_s=0.5)
    assert codes["stubborn"] == -signal.SIGKILL


def test_children_die_with_a_killed_runner(tmp_path: Path) -> None:
    pidfile = tmp_path / "child.pid"
    runner = (
        f"import sys, time; sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})\n"
        "from hil.scenario.processes import ProcessGroup\n"
        "g = ProcessGroup()\n"
        "c = g.start('sleeper', [sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        f"open({str(pidfile)!r}, 'w').write(str(c.proc.pid))\n"
        "time.sleep(60)\n"
    )
    r = subprocess.Popen([PY, "-c", runner])
    wait_until(lambda: pidfile.exists() and pidfile.read_text() != "", 20, "the child pid")
    child = int(pidfile.read_text())
    assert alive(child)
    r.kill()
    r.wait(10)
    deadline = time.monotonic() + 10
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(child), "the child outlived its SIGKILLed runner"


def test_free_ports_are_never_handed_out_twice() -> None:
    """Between a hand-out and its user's bind nobody holds the port, so the kernel may
    offer it again: two parts must still not be given the same one."""
    for kind in (socket.SOCK_STREAM, socket.SOCK_DGRAM):
        ports = [free_port(kind) for _ in range(300)]
        assert len(set(ports)) == len(ports)
