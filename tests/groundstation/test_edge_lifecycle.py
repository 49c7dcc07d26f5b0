"""``a3d edge serve`` as a process: ready file, graceful SIGTERM, SIGKILL, stale cgroups,
and a --help that documents every option."""

from __future__ import annotations

import asyncio
import json
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundstation.cgroups import PARENT_PREFIX, find_cpu_mount
from groundstation.controller import cgroup_unavailable_reason
from onboard.io.offload_client import OffloadClient, OffloadClientConfig, OffloadStatus
from tests.groundstation.edge_harness import jpeg, offload, slow_profile

pytestmark = pytest.mark.hil
REPO = Path(__file__).resolve().parents[2]
A3D = [sys.executable, "-m", "a3d.cli"]
REASON = cgroup_unavailable_reason()


def cpu_base() -> Path | None:
    if REASON is not None:
        return None
    mount = find_cpu_mount(Path("/proc/self/mounts").read_text())
    return mount.base if mount else None


def start_server(tmp: Path, *extra: str) -> tuple[subprocess.Popen[bytes], dict[str, object]]:
    ready = tmp / "ready.json"
    proc = subprocess.Popen(
        [
            *A3D,
            "edge",
            "serve",
            "--insecure",
            "--bind",
            "tcp://127.0.0.1:*",
            "--pub-bind",
            "tcp://127.0.0.1:*",
            "--engine",
            "onnx",
            "--ready-file",
            str(ready),
            *extra,
        ],
        cwd=REPO,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 30
    while not ready.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            err = proc.communicate()[1].decode()
            raise AssertionError(f"edge server did not come up:\n{err}")
        time.sleep(0.02)
    return proc, json.loads(ready.read_text())


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for p in started:
        if p.returncode is None:
            p.kill()
            p.communicate()


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split()[2]
    except OSError:
        return False
    return state != "Z"


def test_sigterm_finishes_in_flight_and_frees_everything(
    tmp_path: Path, procs: list[subprocess.Popen[bytes]]
) -> None:
    stats = tmp_path / "stats.json"
    proc, ready = start_server(
        tmp_path,
        "--edge-profile",
        slow_profile(tmp_path, 0.5),
        "--stats-json",
        str(stats),
        "--shutdown-timeout-s",
        "3",
    )
    procs.append(proc)

    async def run() -> tuple[OffloadStatus, OffloadStatus, float]:
        c = OffloadClient(OffloadClientConfig(str(ready["offload"]), "d1"))
        await c.start()
        try:
            assert await c.wait_connected(10)
            first = await offload(c, jpeg(), deadline_s=30)
            assert first.ok, first.detail
            inflight = asyncio.create_task(offload(c, jpeg(), deadline_s=30))
            await asyncio.sleep(0.1)  # the request is inside its 0.5 s inference
            t0 = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            res = await inflight
            late = await offload(c, jpeg(), deadline_s=2)
            return res.status, late.status, time.monotonic() - t0
        finally:
            await c.close()

    base = cpu_base()
    group = base / f"{PARENT_PREFIX}{proc.pid}" if base else None
    if group is not None:
        assert group.exists()
    status, late, _ = asyncio.run(run())
    assert status is OffloadStatus.OK  # finished, not cut off
    assert late in (OffloadStatus.EDGE_ERROR, OffloadStatus.UNREACHABLE, OffloadStatus.TIMEOUT)
    assert proc.wait(timeout=15) == 0
    err = proc.communicate()[1].decode()
    assert "SIGTERM: shutting down" in err
    if group is not None:
        assert not group.exists(), f"{group} left behind"
    assert not (tmp_path / "ready.json").exists()
    data = json.loads(stats.read_text())
    assert data["counters"]["received"] >= 2
    assert data["drones"][0]["drone_id"] == "d1"


@pytest.mark.skipif(
    REASON is not None, reason=f"cgroup v1/v2 cpu controller not writable: {REASON}"
)
def test_sigkill_leaves_no_worker_and_the_next_server_sweeps(
    tmp_path: Path, procs: list[subprocess.Popen[bytes]]
) -> None:
    proc, ready = start_server(tmp_path)
    procs.append(proc)

    async def one() -> int:
        c = OffloadClient(OffloadClientConfig(str(ready["offload"]), "d1"))
        await c.start()
        try:
            assert await c.wait_connected(10)
            res = await offload(c, jpeg(), deadline_s=30)
            assert res.ok, res.detail
        finally:
            await c.close()
        base = cpu_base()
        assert base is not None
        group = base / f"{PARENT_PREFIX}{proc.pid}"
        return int(next(group.glob("drone-*")).joinpath("cgroup.procs").read_text().split()[0])

    worker = asyncio.run(one())
    assert alive(worker)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 10
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not alive(worker), "the worker outlived its server"
    base = cpu_base()
    assert base is not None
    stale = base / f"{PARENT_PREFIX}{proc.pid}"
    assert stale.exists()  # nobody could clean up after a SIGKILL ...
    (tmp_path / "ready.json").unlink(missing_ok=True)
    second, _ = start_server(tmp_path)
    procs.append(second)
    assert not stale.exists()  # ... until the next server started
    assert not list(Path(tempfile.gettempdir()).glob(f"a3d-edge-{proc.pid}-*"))  # IPC dir too
    second.send_signal(signal.SIGINT)
    assert second.wait(timeout=15) == 0
    assert "removed stale cgroup" in second.communicate()[1].decode()


def test_serve_help_documents_every_option() -> None:
    from a3d.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    edge = sub.choices["edge"]  # type: ignore[index]
    serve = next(a for a in edge._actions if a.dest == "edge_command").choices["serve"]  # type: ignore[index]
    text = serve.format_help()
    for action in serve._actions:
        hidden = getattr(action, "hidden_aliases", ())  # old spellings, still accepted
        for opt in action.option_strings:
            shown = re.search(rf"{re.escape(opt)}(?![\w-])", text) is not None
            assert shown != (opt in hidden), opt
        assert action.help, f"{action.option_strings} has no help"
    out = subprocess.run(
        [*A3D, "edge", "serve", "--help"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout
    for word in ("--allocator", "--edge-cores", "--upper-bound", "--insecure", "--edge-profile"):
        assert word in out


def test_bad_options_are_clear_errors(tmp_path: Path) -> None:
    run = subprocess.run(
        [*A3D, "edge", "serve", "--bind", "tcp://127.0.0.1:*"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2
    assert "a3d: error: CURVE needs --server-key" in run.stderr
    assert "Traceback" not in run.stderr
    run = subprocess.run(
        [*A3D, "edge", "serve", "--insecure", "--edge-profile", "nope"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and "no device profile 'nope'" in run.stderr
