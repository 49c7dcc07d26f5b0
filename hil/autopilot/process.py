"""Start ``a3d hil autopilot`` as a child process on free ports, wait for it, stop it.

For tests, benchmarks and the scenario runner: every port is chosen free on loopback,
so several mocks (and several test runs) coexist. ``url`` is what a MAVSDK client
connects to; the mock sends there and answers whoever talks to it.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from a3d.errors import A3DError
from hil.scenario.processes import free_port

READY = "a3d hil autopilot ready:"


class MockAutopilotProcess:
    def __init__(
        self,
        *args: str,
        gcs: bool = False,
        instance: int = 0,
        env: dict[str, str] | None = None,
        log_path: Path | None = None,
    ) -> None:
        import socket

        # The mock's own UDP ports are handed out too: with 0 the kernel could give it
        # the port another mock sends to before that port's listener binds it.
        self.offboard_port = free_port(socket.SOCK_DGRAM)
        self.gcs_port = free_port(socket.SOCK_DGRAM) if gcs else 0
        self.pose_endpoint = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        self.control_endpoint = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        self.args = [
            "--instance",
            str(instance),
            "--offboard-port",
            str(self.offboard_port),
            "--offboard-local-port",
            str(free_port(socket.SOCK_DGRAM)),
            "--gcs-port",
            str(self.gcs_port),
            "--gcs-local-port",
            str(free_port(socket.SOCK_DGRAM)) if gcs else "0",
            "--pose-endpoint",
            self.pose_endpoint,
            "--control-endpoint",
            self.control_endpoint,
            *args,
        ]
        self._env = {**os.environ, **(env or {})}
        self._log_path = log_path
        self.proc: subprocess.Popen[str] | None = None
        self.output: list[str] = []
        self._ready = threading.Event()
        self._reader: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The MAVSDK connection URL of the offboard API link."""
        return f"udpin://127.0.0.1:{self.offboard_port}"

    @property
    def offboard_local_port(self) -> int:
        """The mock's own UDP port of the offboard link (from its ready line)."""
        for line in self.output:
            m = re.search(r"offboard: udp (\d+) -> \S+?(?: \(local port (\d+)\))?;", line)
            if m:
                return int(m.group(2) or m.group(1))
        raise A3DError("the mock has not reported its offboard port yet")

    @property
    def gcs_url(self) -> str:
        return f"udpin:127.0.0.1:{self.gcs_port}"

    def command(self) -> list[str]:
        return [sys.executable, "-m", "a3d.cli", "hil", "autopilot", *self.args]

    def start(self, timeout_s: float = 20.0) -> MockAutopilotProcess:
        self.proc = subprocess.Popen(
            self.command(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=self._env,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self._ready.wait(timeout_s):
            out = "".join(self.output[-20:])
            self.stop()
            raise A3DError(f"the mock autopilot did not get ready in {timeout_s:g} s:\n{out}")
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        log = open(self._log_path, "w") if self._log_path else None  # noqa: SIM115
        try:
            for line in self.proc.stdout:
                self.output.append(line)
                if log:
                    log.write(line)
                    log.flush()
                if line.startswith(READY):
                    self._ready.set()
        finally:
            if log:
                log.close()

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT (a clean stop), then SIGKILL if it does not end in ``timeout_s``."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        if self._reader is not None:
            self._reader.join(timeout=5.0)
        return self.proc.returncode

    def __enter__(self) -> MockAutopilotProcess:
        return self.start()

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the parent dies (a crashed test or runner
    must not leave a mock autopilot behind)."""
    import ctypes

    pr_set_pdeathsig = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def wait_until(pred: object, timeout_s: float, what: str, poll_s: float = 0.02) -> None:
    """Poll ``pred()`` until true; AssertionError naming ``what`` after ``timeout_s``."""
    assert callable(pred)
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(poll_s)


def start_many(n: int, *args: str) -> list[MockAutopilotProcess]:
    """``n`` mocks (instances 0..n-1), for multi-drone runs; all stopped if one fails."""
    procs: list[MockAutopilotProcess] = []
    try:
        for i in range(n):
            procs.append(MockAutopilotProcess(*args, instance=i).start())
    except BaseException:
        for p in procs:
            with contextlib.suppress(Exception):
                p.stop()
        raise
    return procs


__all__: Sequence[str] = ["MockAutopilotProcess", "start_many", "wait_until"]
