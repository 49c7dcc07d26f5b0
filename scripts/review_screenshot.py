"""Screenshot ``a3d review --web`` of a flight log in headless Chromium (docs/hil.md).

    .venv/bin/a3d hil run --log /tmp/flight.mcap          # a default flight (~2.5 min)
    .venv/bin/python scripts/review_screenshot.py /tmp/flight.mcap docs/figures/review_web.png

It starts ``a3d review LOG --web`` on a free port, opens the printed URL in headless
Chromium (Debian's ``chromium`` package) with a fresh profile, waits for Rerun's web
viewer to load the recording (``--wait-s``, about a minute in software rendering), and
saves a PNG through the DevTools protocol. Everything it starts is stopped at the end.
The DevTools client is the standard library's (a WebSocket is a few framed bytes).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",  # WebGL in software: the viewer renders without a GPU
    "--hide-scrollbars",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(pred: Any, timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(0.2)
    raise SystemExit(f"review_screenshot: timed out waiting for {what}")


class DevTools:
    """A minimal Chrome DevTools Protocol client over one WebSocket (RFC 6455)."""

    def __init__(self, ws_url: str) -> None:
        m = re.match(r"ws://([^:/]+):(\d+)(/.*)", ws_url)
        if m is None:
            raise ValueError(f"not a ws:// URL: {ws_url}")
        host, port, path = m.group(1), int(m.group(2)), m.group(3)
        self.sock = socket.create_connection((host, port), timeout=120)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"DevTools refused the WebSocket: {head[:80]!r}")
        self.next_id = 0

    def _send(self, text: str) -> None:
        data = text.encode()
        mask = os.urandom(4)
        n = len(data)
        if n < 126:
            header = struct.pack("!BB", 0x81, 0x80 | n)
        elif n < 65536:
            header = struct.pack("!BBH", 0x81, 0x80 | 126, n)
        else:
            header = struct.pack("!BBQ", 0x81, 0x80 | 127, n)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
        self.sock.sendall(header + mask + masked)

    def _recv_exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("DevTools closed the WebSocket")
            buf += chunk
        return buf

    def _recv(self) -> str:
        message = b""
        while True:
            b0, b1 = self._recv_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack("!H", self._recv_exact(2))[0]
            elif n == 127:
                n = struct.unpack("!Q", self._recv_exact(8))[0]
            payload = self._recv_exact(n)
            message += payload
            if b0 & 0x80:  # FIN
                return message.decode()

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        self._send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self._recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return dict(reply.get("result", {}))


@contextlib.contextmanager
def started(cmd: list[str], **kw: Any) -> Iterator[subprocess.Popen[str]]:
    proc = subprocess.Popen(cmd, start_new_session=True, text=True, **kw)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", type=Path, help="a flight log (.mcap)")
    ap.add_argument("out", type=Path, help="the PNG to write")
    ap.add_argument("--width", type=int, default=1800, help="window width [px]")
    ap.add_argument("--height", type=int, default=1100, help="window height [px]")
    ap.add_argument(
        "--wait-s", type=float, default=60.0, help="time the viewer gets before the first look"
    )
    ap.add_argument(
        "--max-wait-s",
        type=float,
        default=600.0,
        help="then a screenshot every 15 s until two in a row are the same, at most this long",
    )
    ap.add_argument("--chromium", default="chromium", help="the Chromium executable")
    ns = ap.parse_args()
    if not ns.log.is_file():
        raise SystemExit(f"review_screenshot: no log {ns.log}; make one: a3d hil run --log LOG")
    browser = shutil.which(ns.chromium)
    if browser is None:
        raise SystemExit(f"review_screenshot: no {ns.chromium}; apt-get install -y chromium")
    port = free_port()
    review = [sys.executable, "-m", "a3d.cli", "review", str(ns.log), "--web", "--quiet"]
    review += ["--port", str(port)]
    with (
        started(review, stdout=subprocess.PIPE) as rv,
        tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile,
    ):
        assert rv.stdout is not None
        url = ""
        for line in rv.stdout:
            print(line.rstrip())
            if line.strip().startswith("open http"):
                url = line.split("open", 1)[1].strip()
                break
        if not url:
            raise SystemExit(f"review_screenshot: a3d review printed no URL (exit {rv.wait()})")
        devtools_port = free_port()
        cmd = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}"]
        cmd += [f"--window-size={ns.width},{ns.height}", f"--remote-debugging-port={devtools_port}"]
        cmd.append("about:blank")
        with started(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL):

            def page_ws() -> str:
                with contextlib.suppress(OSError, ValueError):
                    with urllib.request.urlopen(
                        f"http://127.0.0.1:{devtools_port}/json/list", timeout=2
                    ) as r:
                        pages = [t for t in json.load(r) if t.get("type") == "page"]
                    if pages:
                        return str(pages[0]["webSocketDebuggerUrl"])
                return ""

            dt = DevTools(wait_for(page_ws, 60, "Chromium's DevTools"))
            dt.call(
                "Emulation.setDeviceMetricsOverride",
                width=ns.width,
                height=ns.height,
                deviceScaleFactor=1,
                mobile=False,
            )
            dt.call("Page.navigate", url=url)
            print(f"waiting {ns.wait_s:.0f} s for the viewer to load ...", flush=True)
            time.sleep(ns.wait_s)
            # Loading shows progress (and a latency figure that changes); a viewer that has
            # loaded everything draws the same picture twice.
            shot = dt.call("Page.captureScreenshot", format="png")["data"]
            t_end = time.monotonic() + ns.max_wait_s - ns.wait_s
            while time.monotonic() < t_end:
                time.sleep(15)
                again = dt.call("Page.captureScreenshot", format="png")["data"]
                if again == shot:
                    break
                shot = again
            else:
                print("the viewer had not settled; saving the last screenshot", flush=True)
    ns.out.parent.mkdir(parents=True, exist_ok=True)
    ns.out.write_bytes(base64.b64decode(shot))
    print(f"wrote {ns.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
