"""cgroup CPU quotas: the real v1/v2 controller where writable, file formats, the sweep."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from groundstation import cgroups
from groundstation.cgroups import CgroupTree, CpuCgroup, CpuCgroupMount, find_cpu_mount
from groundstation.controller import cgroup_unavailable_reason

REASON = cgroup_unavailable_reason()
needs_cgroups = pytest.mark.skipif(
    REASON is not None, reason=f"cgroup v1/v2 cpu controller not writable: {REASON}"
)

V1_MOUNTS = """\
tmpfs /sys/fs/cgroup tmpfs rw,relatime,mode=755 0 0
cgroup /sys/fs/cgroup/cpu cgroup rw,relatime,cpu 0 0
cgroup /sys/fs/cgroup/cpuacct cgroup rw,relatime,cpuacct 0 0
cgroup2 /sys/fs/cgroup/unified cgroup2 rw,relatime 0 0
"""


def test_finds_the_v1_cpu_controller() -> None:
    assert find_cpu_mount(V1_MOUNTS) == CpuCgroupMount(1, Path("/sys/fs/cgroup/cpu"))
    assert find_cpu_mount("proc /proc proc rw 0 0\n") is None


def test_finds_a_v2_tree_only_with_the_cpu_controller(tmp_path: Path) -> None:
    (tmp_path / "cgroup.controllers").write_text("memory pids\n")
    mounts = f"cgroup2 {tmp_path} cgroup2 rw 0 0\n"
    assert find_cpu_mount(mounts) is None
    (tmp_path / "cgroup.controllers").write_text("cpuset cpu io memory pids\n")
    assert find_cpu_mount(mounts) == CpuCgroupMount(2, tmp_path)


def test_v2_file_formats(tmp_path: Path) -> None:
    """cpu.max and subtree_control as the kernel expects them (on a plain directory: this
    machine's cpu controller is on v1, so v2 is checked for its formats only)."""
    (tmp_path / "cgroup.subtree_control").write_text("")
    tree = CgroupTree(CpuCgroupMount(2, tmp_path), owner_pid=4242)
    tree.create()
    assert (tmp_path / "cgroup.subtree_control").read_text() == "+cpu"
    assert (tmp_path / "a3d-edge-4242" / "cgroup.subtree_control").read_text() == "+cpu"
    cg = tree.child("drone-d1")
    cg.set_cpu_limit(0.3)
    assert (cg.path / "cpu.max").read_text() == "30000 100000"
    assert cg.cpu_limit() == pytest.approx(0.3)
    cg.set_cpu_limit(None)
    assert (cg.path / "cpu.max").read_text() == "max 100000"
    assert cg.cpu_limit() is None


def test_quota_has_the_kernel_minimum() -> None:
    assert cgroups.quota_us(0.1) == 10_000
    assert cgroups.quota_us(0.001) == cgroups.MIN_QUOTA_US
    with pytest.raises(ValueError):
        cgroups.quota_us(0.0)


@needs_cgroups
def test_real_quota_is_enforced_and_removed() -> None:
    mount = find_cpu_mount(Path("/proc/self/mounts").read_text())
    assert mount is not None
    tree = CgroupTree(mount)
    tree.create()
    try:
        cg = tree.child("quota-test")
        cg.set_cpu_limit(0.2)
        assert cg.cpu_limit() == pytest.approx(0.2)
        # The child spins for 1 s of wall time and reports its own CPU time: with 0.2 cores
        # it gets about 0.2 s (never more, whatever else the machine is doing), and the
        # kernel reports the group throttled.
        spin = (
            "import sys, time\n"
            "sys.stdin.readline()\n"
            "t = time.monotonic()\n"
            "while time.monotonic() - t < 1.0: pass\n"
            "print(time.process_time())\n"
        )
        proc = subprocess.Popen(
            [sys.executable, "-c", spin], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        cg.add_process(proc.pid)
        assert proc.pid in cg.pids()
        out, _ = proc.communicate("go\n", timeout=10)
        cpu_s = float(out)
        assert cpu_s < 0.2 * 1.0 * 1.5 + 0.05  # + interpreter start-up before the spin
        assert cg.throttled_s() > 0.1
    finally:
        tree.remove()
    assert not tree.parent.path.exists()


@needs_cgroups
def test_sweep_removes_groups_of_dead_servers() -> None:
    mount = find_cpu_mount(Path("/proc/self/mounts").read_text())
    assert mount is not None
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = CgroupTree(mount, owner_pid=dead.pid)
    stale.create()
    stale.child("drone-x")
    live = CgroupTree(mount)  # this process: alive, must stay
    live.create()
    try:
        removed = cgroups.sweep_stale(mount)
        assert stale.parent.path in removed
        assert not stale.parent.path.exists()
        assert live.parent.path.exists()
    finally:
        live.remove()
        if stale.parent.path.exists():
            stale.remove()


@needs_cgroups
def test_remove_kills_what_is_left_inside() -> None:
    mount = find_cpu_mount(Path("/proc/self/mounts").read_text())
    assert mount is not None
    tree = CgroupTree(mount)
    tree.create()
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        tree.child("left").add_process(proc.pid)
        tree.remove()
        assert proc.wait(timeout=5) != 0
        assert not tree.parent.path.exists()
    finally:
        proc.kill()
        proc.wait()


def test_cgroup_remove_of_a_missing_group_is_quiet(tmp_path: Path) -> None:
    CpuCgroup(tmp_path / "gone", 1).remove()
