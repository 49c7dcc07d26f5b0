"""The edge server's IPC directories: a dead server's is swept, a live one's is kept."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from groundstation.endpoints import IPC_PREFIX, new_ipc_dir, sweep_stale_ipc_dirs


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_sweep_removes_only_dead_servers_dirs(tmp_path: Path) -> None:
    mine = new_ipc_dir(tmp_path)
    assert mine.name.startswith(f"{IPC_PREFIX}{os.getpid()}-")
    dead = tmp_path / f"{IPC_PREFIX}{_dead_pid()}-abc123"
    dead.mkdir()
    (dead / "offload.sock").write_text("")
    other = tmp_path / f"{IPC_PREFIX}not-a-pid"  # not ours by name: left alone
    other.mkdir()

    assert sweep_stale_ipc_dirs(tmp_path) == [dead]
    assert mine.is_dir() and other.is_dir() and not dead.exists()
