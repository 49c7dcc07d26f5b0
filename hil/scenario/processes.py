"""Child processes of a HIL flight, supervised as one group.

Every part of a flight (edge server, autopilot, camera, link, onboard app) runs as its own
process. A :class:`ProcessGroup` starts them, watches them, and stops them all, in the
reverse order of starting, on a clean end, on Ctrl-C and on the crash of any of them:
SIGTERM first (each part shuts down gracefully: the onboard app lands, the edge frees its
cgroups), SIGKILL after a grace period. Children get ``PR_SET_PDEATHSIG`` so that even a
SIGKILLed runner leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from a3d.errors import A3DError

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


class ProcessFailed(A3DError):
    """A part of the flight exited when it should not have."""


def _die_with_parent() -> None:  # runs in the child between fork and exec
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


# (kind, port) pairs this process handed out: nobody holds a port between its hand-out
# and the bind of whoever it is for, so the kernel may offer it again meanwhile.
_HANDED_OUT: set[tuple[int, int]] = set()


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port on loopback that is free now (the kernel picks it) and that this process
    has not handed out before: two parts given "free" ports in a row must not get the
    same one (seen as EADDRINUSE when two mock autopilots started side by side)."""
    for _ in range(100):
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind(("127.0.0.1", 0))
            port: int = s.getsockname()[1]
        if (kind, port) not in _HANDED_OUT:
            _HANDED_OUT.add((kind, port))
            return port
    raise A3DError("no loopback port left that this process has not handed out already")


def a3d_command(*args: str) -> list[str]:
    """``a3d ARGS`` run by this interpreter (no reliance on PATH)."""
    return [sys.executable, "-m", "a3d.cli", *args]


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen[bytes]
    log_path: Path | None
    critical: bool
    started_s: float = field(default_factory=time.monotonic)

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def tail(self, lines: int = 15) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        text = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])


def crash_line(c: Child, rc: int) -> str:
    """``NAME exited with code RC: LAST LINE (its output: PATH)``: one line, since a
    summary's end reason and an error message are one line each."""
    last = next((line.strip() for line in reversed(c.tail().splitlines()) if line.strip()), "")
    said = f": {last}" if last else " without a word"
    where = f" (its output: {c.log_path})" if c.log_path is not None else ""
    return f"{c.name} exited with code {rc}{said}{where}"


class ProcessGroup:
    """Starts, watches and stops the processes of one flight."""

    def __init__(self, log_dir: Path | None = None, env: dict[str, str] | None = None) -> None:
        self.log_dir = log_dir
        self.env = {**os.environ, **(env or {})}
        self.children: list[Child] = []
        self._files: list[IO[bytes]] = []

    def start(
        self,
        name: str,
        argv: Sequence[str],
        *,
        critical: bool = True,
        env: dict[str, str] | None = None,
        give_fds: Sequence[int] = (),
    ) -> Child:
        """Start ``argv``; its output goes to ``<log_dir>/<name>.log``.

        A ``critical`` child ending early fails the flight (see :meth:`check`).
        ``give_fds`` are inherited by the child and closed here (they are its own:
        the read ends of its secret pipes).
        """
        log_path = None
        out: IO[bytes] | int = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log_path = self.log_dir / f"{name}.log"
            f = open(log_path, "wb")  # noqa: SIM115 - closed in stop_all()
            self._files.append(f)
            out = f
        proc = subprocess.Popen(
            list(argv),
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**self.env, **(env or {})},
            preexec_fn=_die_with_parent,
            start_new_session=True,  # Ctrl-C in the terminal reaches the runner only
            pass_fds=tuple(give_fds),
        )
        for fd in give_fds:
            os.close(fd)
        child = Child(name, list(argv), proc, log_path, critical)
        self.children.append(child)
        log.info("started %s (pid %d): %s", name, proc.pid, " ".join(argv))
        return child

    def check(self) -> None:
        """Raise :class:`ProcessFailed` if a critical child has exited."""
        self.check_except(set())

    def check_except(self, names: set[str]) -> None:
        """As :meth:`check`, but the children in ``names`` may exit (they end by design)."""
        crash = self.crash_except(names)
        if crash is not None:
            raise ProcessFailed(crash)

    def crash_except(self, names: set[str]) -> str | None:
        """The first critical child not in ``names`` that has exited, in one line (its
        name, exit code, last line of output and where the rest is), or None."""
        for c in self.children:
            rc = c.returncode
            if rc is not None and c.critical and c.name not in names:
                return crash_line(c, rc)
        return None

    def signal(self, child: Child, sig: int = signal.SIGTERM) -> None:
        """Ask ``child`` to stop (SIGTERM by default) without waiting for it."""
        if child.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                child.proc.send_signal(sig)

    def kill(self, child: Child) -> None:
        """SIGKILL ``child`` and its process group at once (fault injection)."""
        if child.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.proc.pid, signal.SIGKILL)
            child.proc.wait(10.0)

    def wait_for(self, child: Child, timeout_s: float) -> int | None:
        """Wait for ``child`` to exit by itself; None if it is still running."""
        try:
            return child.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, child: Child, grace_s: float = 10.0) -> int:
        if child.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                child.proc.send_signal(signal.SIGTERM)
            try:
                child.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.0f s: killing it", child.name, grace_s)
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.proc.pid, signal.SIGKILL)
                child.proc.wait(5.0)
        rc = child.proc.returncode
        assert rc is not None
        return rc

    def stop_all(self, grace_s: float = 10.0) -> dict[str, int]:
        """Stop every child, newest first; returns their exit codes."""
        codes: dict[str, int] = {}
        for child in reversed(self.children):
            codes[child.name] = self.stop(child, grace_s)
        for f in self._files:
            f.close()
        self._files.clear()
        return codes

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


def wait_until(
    predicate: object,
    timeout_s: float,
    what: str,
    group: ProcessGroup | None = None,
    poll_s: float = 0.05,
) -> None:
    """Poll ``predicate()`` until true; a critical child's death or the timeout raise."""
    assert callable(predicate)
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if group is not None:
            group.check()
        if time.monotonic() > deadline:
            raise ProcessFailed(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(poll_s)
