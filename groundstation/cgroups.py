"""Linux cgroup CPU quotas, v1 (``cpu.cfs_quota_us``/``cpu.cfs_period_us``) and v2 (``cpu.max``).

What Docker's ``--cpus`` does: a share of c cores is a quota of c x period microseconds
of CPU time per period, enforced by the kernel's CFS bandwidth control. The edge server
makes one parent group per server process, ``a3d-edge-<pid>``, under the cpu
controller's mount (v1) or under a delegated v2 group, and one child per drone
(``drone-<id>-<n>``). ``CgroupTree.remove`` deletes everything it made; ``sweep_stale``
removes the groups of server processes that died without cleaning up.

v2 notes: a group with controllers enabled for its children cannot hold processes ("no
internal processes"), so the parent holds none and ``+cpu`` is written to the
``cgroup.subtree_control`` of the base and of the parent.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import signal
import time
from dataclasses import dataclass
from pathlib import Path

from a3d.errors import A3DError

log = logging.getLogger(__name__)

PERIOD_US = 100_000
MIN_QUOTA_US = 1_000  # the kernel refuses less
PARENT_PREFIX = "a3d-edge-"
_PARENT_RE = re.compile(rf"{PARENT_PREFIX}(\d+)")


class CgroupError(A3DError):
    """A cgroup operation failed; the message says which file and why."""


@dataclass(frozen=True)
class CpuCgroupMount:
    version: int  # 1 or 2
    base: Path  # where our parent groups go


def find_cpu_mount(mounts_text: str) -> CpuCgroupMount | None:
    """The cpu controller's mount from ``/proc/self/mounts`` text (v1 preferred: on a
    hybrid system the cpu controller is bound to v1 and the v2 tree has none)."""
    v2: Path | None = None
    for line in mounts_text.splitlines():
        parts = line.split()
        if len(parts) < 4:
            continue
        target, fstype, options = parts[1], parts[2], parts[3].split(",")
        if fstype == "cgroup" and "cpu" in options:
            return CpuCgroupMount(1, Path(target))
        if fstype == "cgroup2" and v2 is None:
            v2 = Path(target)
    if v2 is not None and "cpu" in _read(v2 / "cgroup.controllers", "").split():
        return CpuCgroupMount(2, v2)
    return None


def _read(path: Path, default: str | None = None) -> str:
    try:
        return path.read_text()
    except OSError:
        if default is not None:
            return default
        raise


def _write(path: Path, value: str) -> None:
    try:
        with open(path, "w") as fh:
            fh.write(value)
    except OSError as exc:
        raise CgroupError(f"cannot write {value!r} to {path}: {exc.strerror}") from None


def quota_us(cores: float, period_us: int = PERIOD_US) -> int:
    """CFS quota for ``cores`` (at least the kernel's minimum)."""
    if not cores > 0:
        raise ValueError(f"a CPU quota needs cores > 0, got {cores}")
    return max(MIN_QUOTA_US, round(cores * period_us))


class CpuCgroup:
    """One cgroup directory with a CPU limit."""

    def __init__(self, path: Path, version: int) -> None:
        self.path = path
        self.version = version

    def set_cpu_limit(self, cores: float | None, period_us: int = PERIOD_US) -> None:
        """Limit to ``cores`` (None: unlimited)."""
        if self.version == 1:
            _write(self.path / "cpu.cfs_period_us", str(period_us))
            q = -1 if cores is None else quota_us(cores, period_us)
            _write(self.path / "cpu.cfs_quota_us", str(q))
        else:
            q_s = "max" if cores is None else str(quota_us(cores, period_us))
            _write(self.path / "cpu.max", f"{q_s} {period_us}")

    def cpu_limit(self) -> float | None:
        """The limit as the kernel has it (None: unlimited)."""
        if self.version == 1:
            q = int(_read(self.path / "cpu.cfs_quota_us"))
            p = int(_read(self.path / "cpu.cfs_period_us"))
        else:
            q_s, p_s = _read(self.path / "cpu.max").split()
            if q_s == "max":
                return None
            q, p = int(q_s), int(p_s)
        return None if q < 0 else q / p

    def add_process(self, pid: int) -> None:
        _write(self.path / "cgroup.procs", str(pid))

    def pids(self) -> list[int]:
        text = _read(self.path / "cgroup.procs", "")
        return [int(t) for t in text.split()]

    def throttled_s(self) -> float:
        """Total time the group was throttled (both versions report it in cpu.stat)."""
        stat = dict(
            line.split(maxsplit=1) for line in _read(self.path / "cpu.stat", "").splitlines()
        )
        if "throttled_usec" in stat:
            return int(stat["throttled_usec"]) / 1e6
        return int(stat.get("throttled_time", "0")) / 1e9

    def remove(self, timeout_s: float = 2.0) -> None:
        """Kill what is left inside and remove the directory."""
        deadline = time.monotonic() + timeout_s
        while True:
            for pid in self.pids():
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            try:
                os.rmdir(self.path)
                return
            except FileNotFoundError:
                return
            except OSError as exc:
                # EBUSY while killed processes are still exiting.
                if exc.errno != errno.EBUSY or time.monotonic() > deadline:
                    raise CgroupError(f"cannot remove {self.path}: {exc.strerror}") from None
            time.sleep(0.01)


class CgroupTree:
    """The parent group of one server process and its per-drone children."""

    def __init__(self, mount: CpuCgroupMount, owner_pid: int | None = None) -> None:
        self.mount = mount
        self.owner_pid = os.getpid() if owner_pid is None else owner_pid
        self.parent = CpuCgroup(mount.base / f"{PARENT_PREFIX}{self.owner_pid}", mount.version)
        self.children: dict[str, CpuCgroup] = {}

    @property
    def backend(self) -> str:
        return f"cgroup-v{self.mount.version}"

    def create(self) -> None:
        if self.mount.version == 2:
            _enable_cpu_controller(self.mount.base)
        try:
            self.parent.path.mkdir(exist_ok=True)
        except OSError as exc:
            raise CgroupError(f"cannot create {self.parent.path}: {exc.strerror}") from None
        if self.mount.version == 2:
            _enable_cpu_controller(self.parent.path)

    def child(self, name: str) -> CpuCgroup:
        if name in self.children:
            return self.children[name]
        path = self.parent.path / name
        try:
            path.mkdir(exist_ok=True)
        except OSError as exc:
            raise CgroupError(f"cannot create {path}: {exc.strerror}") from None
        cg = CpuCgroup(path, self.mount.version)
        self.children[name] = cg
        return cg

    def remove_child(self, name: str) -> None:
        cg = self.children.pop(name, None)
        if cg is not None:
            cg.remove()

    def remove(self) -> None:
        """Remove every group this tree made (children first)."""
        errors = []
        for name in list(self.children):
            try:
                self.remove_child(name)
            except CgroupError as exc:
                errors.append(str(exc))
        for leftover in _subdirs(self.parent.path):
            try:
                CpuCgroup(leftover, self.mount.version).remove()
            except CgroupError as exc:
                errors.append(str(exc))
        try:
            self.parent.remove()
        except CgroupError as exc:
            errors.append(str(exc))
        if errors:
            raise CgroupError("; ".join(errors))


def _enable_cpu_controller(group: Path) -> None:
    control = group / "cgroup.subtree_control"
    if "cpu" in _read(control, "").split():
        return
    _write(control, "+cpu")


def _subdirs(path: Path) -> list[Path]:
    try:
        return [p for p in path.iterdir() if p.is_dir()]
    except OSError:
        return []


def is_live_server(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A recycled pid belongs to some other program: only a Python process can be ours.
    cmdline = _read(Path(f"/proc/{pid}/cmdline"), "")
    return "python" in cmdline or "a3d" in cmdline


def sweep_stale(mount: CpuCgroupMount) -> list[Path]:
    """Remove the groups of edge servers that are no longer running. Returns them."""
    removed = []
    for parent in _subdirs(mount.base):
        m = _PARENT_RE.fullmatch(parent.name)
        if m is None or int(m.group(1)) == os.getpid() or is_live_server(int(m.group(1))):
            continue
        try:
            for child in _subdirs(parent):
                CpuCgroup(child, mount.version).remove()
            CpuCgroup(parent, mount.version).remove()
        except CgroupError as exc:
            log.warning("stale cgroup %s could not be removed: %s", parent, exc)
            continue
        removed.append(parent)
    return removed


def probe(mount: CpuCgroupMount | None) -> str | None:
    """None when per-drone CPU quotas can be enforced here, else the reason why not."""
    if mount is None:
        return "no cgroup v1 cpu controller and no cgroup v2 with the cpu controller mounted"
    test = CgroupTree(mount, owner_pid=os.getpid())
    name = f"probe-{os.getpid()}-{time.monotonic_ns()}"
    try:
        test.create()
        cg = test.child(name)
        cg.set_cpu_limit(0.5)
        if cg.cpu_limit() != 0.5:
            return f"{cg.path}: quota written but read back as {cg.cpu_limit()}"
    except (CgroupError, OSError, ValueError) as exc:
        return f"cgroup v{mount.version} cpu controller at {mount.base} not writable: {exc}"
    finally:
        with contextlib.suppress(CgroupError, OSError):
            test.remove_child(name)
        with contextlib.suppress(OSError):  # still in use by this process's controller
            os.rmdir(test.parent.path)
    return None
