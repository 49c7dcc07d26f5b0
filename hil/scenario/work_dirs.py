"""A HIL flight's temporary folder (public keys, the edge's ready file, the route map):
named by the runner's pid, removed when the flight ends however it ends, and, when the
runner was SIGKILLed and could not, removed by the next run.

Only our own leftovers are touched: ``a3d-hil-PID-*`` folders in the temporary folder,
owned by this user, whose PID no longer runs. A folder of a runner that is alive (a
flight on the same desk) is left alone.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)

PREFIX = "a3d-hil-"
_NAME = re.compile(rf"{PREFIX}(?P<pid>\d+)-")


def new_work_dir() -> Path:
    """A new folder ``a3d-hil-PID-XXXX`` (PID: this process) in the temporary folder."""
    return Path(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-"))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


def remove_dead_work_dirs(root: Path | None = None) -> list[Path]:
    """Remove the work folders of runners that died without removing them; returns them."""
    base = Path(root) if root is not None else Path(tempfile.gettempdir())
    removed: list[Path] = []
    try:
        entries = list(base.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _NAME.match(p.name)
        if m is None or p.is_symlink() or not p.is_dir():
            continue
        try:
            if p.stat().st_uid != os.getuid():
                continue
        except OSError:
            continue
        pid = int(m.group("pid"))
        if pid == os.getpid() or _alive(pid):
            continue
        shutil.rmtree(p, ignore_errors=True)
        if not p.exists():
            removed.append(p)
    if removed:
        log.info("removed %d work folders of runners that had died: %s", len(removed), removed)
    return removed
