"""Where the edge server's sockets live: whether an endpoint is reachable from this
machine only, and the per-process directory of its IPC sockets (named after the server's
pid, so the next server can tell and remove the directory of one that died)."""

from __future__ import annotations

import ipaddress
import os
import re
import shutil
import tempfile
from pathlib import Path

from groundstation.cgroups import is_live_server

IPC_PREFIX = "a3d-edge-"
_IPC_RE = re.compile(rf"{IPC_PREFIX}(\d+)-\w+")


def new_ipc_dir(tmp: Path) -> Path:
    """A fresh IPC directory of this process under ``tmp``."""
    return Path(tempfile.mkdtemp(prefix=f"{IPC_PREFIX}{os.getpid()}-", dir=tmp))


def is_loopback(endpoint: str) -> bool:
    """Whether a bound ZeroMQ endpoint is reachable from this machine only."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    host = endpoint.removeprefix("tcp://").rpartition(":")[0].strip("[]")
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def sweep_stale_ipc_dirs(tmp: Path) -> list[Path]:
    """Remove the IPC directories of edge servers that died without cleaning up."""
    removed = []
    for d in tmp.glob(f"{IPC_PREFIX}*"):
        m = _IPC_RE.fullmatch(d.name)
        if m is None or not d.is_dir() or is_live_server(int(m.group(1))):
            continue
        shutil.rmtree(d, ignore_errors=True)
        removed.append(d)
    return removed
