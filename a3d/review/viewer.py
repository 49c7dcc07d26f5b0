"""Opening a Rerun recording: the native viewer, or the web viewer served to a browser.

The viewer is the ``rerun`` executable that the rerun-sdk package installs next to the
running interpreter (a virtualenv's ``bin``), which is also the one whose version matches
the recording; ``PATH`` is the fallback. A viewer that cannot start is an
:class:`~a3d.errors.A3DError` with one line saying why and what to do instead.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from a3d.errors import A3DError
from a3d.extras import install_hint

START_TIMEOUT_S = 30.0


class ViewerError(A3DError):
    """The Rerun viewer is missing or could not start."""


def rerun_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rerun-sdk")
    except PackageNotFoundError:
        return "?"


def viewer_executable() -> Path:
    """The ``rerun`` viewer of this environment (next to ``sys.executable``, else PATH)."""
    name = "rerun.exe" if os.name == "nt" else "rerun"
    here = Path(sys.executable).parent / name
    if here.is_file() and os.access(here, os.X_OK):
        return here
    found = shutil.which("rerun")
    if found:
        return Path(found)
    version = rerun_version()
    if version == "?":  # no rerun-sdk at all: neither a viewer nor a recording
        raise ViewerError(f"the review needs Rerun: {install_hint('rerun')}")
    raise ViewerError(
        f"no Rerun viewer next to {sys.executable} or on PATH; hint: "
        f"`{sys.executable} -m pip install rerun-sdk=={version}`, or write a "
        "recording with --save OUT.rrd"
    )


def _last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    # Rerun logs with ANSI colours; keep the text.
    text = lines[-1] if lines else ""
    while "\x1b[" in text:
        a = text.index("\x1b[")
        b = text.find("m", a)
        text = text[:a] + text[b + 1 :] if b >= 0 else text[:a]
    return text


def _has_display() -> bool:
    """On Linux a window needs X11 or Wayland; other systems always have a desktop."""
    env = os.environ
    return not sys.platform.startswith("linux") or bool(
        env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")
    )


def open_native(rrd: Path, settle_s: float = 3.0) -> int:
    """Open ``rrd`` in a native viewer window (left running); returns its pid."""
    if not _has_display():
        raise ViewerError(
            "no display here (DISPLAY and WAYLAND_DISPLAY are unset), so no viewer window "
            "can open; hint: `a3d review LOG --web` serves it to a browser (over an SSH "
            "tunnel from a headless ground station), or --save OUT.rrd"
        )
    exe = viewer_executable()
    err = rrd.with_suffix(".viewer.log")
    with open(err, "wb") as fh:
        proc = subprocess.Popen([str(exe), str(rrd)], stdout=fh, stderr=fh, start_new_session=True)
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            why = _last_line(err) or f"exit code {proc.returncode}"
            raise ViewerError(
                f"the Rerun viewer ({exe}) stopped at once: {why}; hint: --web serves the "
                "recording to a browser instead"
            )
        time.sleep(0.1)
    return proc.pid


@dataclass(frozen=True)
class WebViewer:
    url: str
    web_port: int
    grpc_port: int
    process: subprocess.Popen[bytes]


def _port_open(host: str, port: int) -> bool:
    with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=0.5):
        return True
    return False


def _port_taken(bind: str, port: int) -> str:
    """Why ``port`` cannot be listened on at ``bind`` ('' if it can)."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        # As a server does: a port whose last connection lingers in TIME_WAIT is free.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((bind, port))
        except OSError as exc:
            return exc.strerror or str(exc)
    return ""


def _url_host(bind: str) -> str:
    if bind in ("0.0.0.0", "::", ""):
        return socket.gethostname()
    return f"[{bind}]" if ":" in bind else bind


def viewer_url(bind: str, web_port: int, grpc_port: int) -> str:
    """The address a browser opens: the web viewer, told where the recording is served."""
    host = _url_host(bind)
    grpc = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={urllib.parse.quote(grpc, safe='')}"


@contextlib.contextmanager
def serve_web(rrd: Path, bind: str, web_port: int, grpc_port: int) -> Iterator[WebViewer]:
    """Serve ``rrd`` with Rerun's web viewer on ``bind``; stops it on exit."""
    exe = viewer_executable()
    for p in (web_port, grpc_port):
        if not 1 <= p <= 65535:
            raise ViewerError(f"port {p} is not a TCP port (1..65535)")
        why = _port_taken(bind, p)
        if why:
            raise ViewerError(
                f"the Rerun web viewer did not start: port {p} on {bind or '*'} is taken "
                f"({why}); hint: another --port (the recording is served on --port + 1 too)"
            )
    err = rrd.with_suffix(".viewer.log")
    cmd = [
        str(exe),
        "--serve-web",
        "--bind",
        bind,
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
        str(rrd),
    ]
    with open(err, "wb") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=fh, start_new_session=True)
    try:
        probe = "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (_port_open(probe, web_port) and _port_open(probe, grpc_port)):
            if proc.poll() is not None:
                why = _last_line(err) or f"exit code {proc.returncode}"
                raise ViewerError(
                    f"the Rerun web viewer did not start: {why}; hint: another --port "
                    "(the recording is served on --port + 1 too) or --bind"
                )
            if time.monotonic() > deadline:
                raise ViewerError(
                    f"the Rerun web viewer did not listen on {bind}:{web_port} within "
                    f"{START_TIMEOUT_S:.0f} s; see {err}"
                )
            time.sleep(0.1)
        yield WebViewer(viewer_url(bind, web_port, grpc_port), web_port, grpc_port, proc)
    finally:
        _stop_group(proc)
        with contextlib.suppress(OSError):
            err.unlink()


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    """Stop the viewer and what it started: the ``rerun`` on PATH is a Python launcher
    that runs the real binary as its child, in the group it leads."""
    for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            continue
        # The launcher is gone; give its child the same signal's time to go too.
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Inside: SIGTERM stops the program as Ctrl-C does (so a served viewer is stopped)."""

    def stop(_sig: int, _frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def wait_for_interrupt(proc: subprocess.Popen[bytes]) -> bool:
    """Block until Ctrl-C (True) or until the viewer exits by itself (False)."""
    try:
        while proc.poll() is None:
            time.sleep(0.2)
    except KeyboardInterrupt:
        return True
    return False
