"""The container controller: starts a drone's serving container and sets its CPU share.

One interface, so that other isolation backends can follow the cgroup one:

* ``CgroupController`` (real, used now): the container is a worker process in its own
  cgroup (``a3d-edge-<pid>/drone-<id>-<n>``, n counting launches) whose CFS quota is the
  share; v1 or v2.
* ``ThreadLimitController``: the fallback where cgroups cannot be written; nothing is
  enforced by the kernel, the engine's thread count alone follows the share.
* Docker (not implemented here: no Docker engine on this machine): ``launch`` would be
  ``client.containers.run(image, argv, nano_cpus=round(cores * 1e9), detach=True,
  volumes={ipc_dir: ...})`` so the worker reaches the front end's IPC socket, ``set_cpu``
  ``container.update(nano_cpus=...)`` (what ``docker update --cpus`` does), ``destroy``
  ``container.stop(timeout=...)`` then ``remove()``.
* Kubernetes (not implemented): one pod per drone, ``set_cpu`` an in-place resize, a
  patch of ``spec.containers[0].resources.{requests,limits}.cpu`` through the pod's
  ``resize`` subresource (InPlacePodVerticalScaling, resizePolicy NotRequired for cpu).

Shares given to a controller are in host cores; the caller scales them.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from a3d.errors import ConfigError
from groundstation import cgroups
from groundstation.cgroups import CgroupTree, CpuCgroup, CpuCgroupMount

log = logging.getLogger(__name__)

# Writes the shell's own pid into the cgroup, then execs the worker: the worker is
# confined from its first instruction (no window in which it runs unlimited).
_ENTER_CGROUP = 'echo $$ > "$0" && exec "$@"'


@dataclass
class Container:
    """A started serving container: its worker process and its confinement."""

    name: str
    process: asyncio.subprocess.Process
    cores: float | None = None  # the enforced share (host cores), None before set
    cgroup: CpuCgroup | None = field(default=None, repr=False)

    @property
    def pid(self) -> int:
        return self.process.pid


class ContainerController(ABC):
    backend: str
    enforces_cpu: bool

    @abstractmethod
    async def launch(self, name: str, argv: Sequence[str], cores: float) -> Container:
        """Start ``argv`` as the container ``name`` confined to ``cores``."""

    @abstractmethod
    def set_cpu(self, container: Container, cores: float) -> None:
        """Change the container's share (effective at once)."""

    async def destroy(self, container: Container, timeout_s: float = 2.0) -> int | None:
        """Stop the worker (SIGTERM, then SIGKILL after ``timeout_s``) and free it all."""
        proc = container.process
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), timeout_s)
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        self._release(container)
        return proc.returncode

    def _release(self, container: Container) -> None:  # noqa: B027 (optional hook)
        """Free what the container held besides its process."""

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Free everything this controller made (after every container is destroyed)."""


async def _spawn(argv: Sequence[str]) -> asyncio.subprocess.Process:
    # A new session: a Ctrl-C in the server's terminal reaches the server only, which
    # then stops its workers in order.
    return await asyncio.create_subprocess_exec(
        *argv, stdin=asyncio.subprocess.DEVNULL, start_new_session=True
    )


class ThreadLimitController(ContainerController):
    """No kernel quota: each worker runs unconfined with threads = ceil(share)."""

    backend = "threads"
    enforces_cpu = False

    async def launch(self, name: str, argv: Sequence[str], cores: float) -> Container:
        return Container(name, await _spawn(argv), cores)

    def set_cpu(self, container: Container, cores: float) -> None:
        container.cores = cores


class CgroupController(ContainerController):
    """Each container in its own cgroup under this server's parent group."""

    enforces_cpu = True

    def __init__(self, mount: CpuCgroupMount) -> None:
        self._launches = 0
        self.tree = CgroupTree(mount)
        self.backend = self.tree.backend
        swept = cgroups.sweep_stale(mount)
        for path in swept:
            log.warning("removed stale cgroup %s of an edge server that is gone", path)
        self.tree.create()

    async def launch(self, name: str, argv: Sequence[str], cores: float) -> Container:
        # A group per launch (drone-<id>-<n>): a restarted or returning drone's new worker
        # never shares a group with the old one that is still being torn down.
        self._launches += 1
        cg = self.tree.child(f"{name}-{self._launches}")
        cg.set_cpu_limit(cores)
        proc = await _spawn(["/bin/sh", "-c", _ENTER_CGROUP, str(cg.path / "cgroup.procs"), *argv])
        return Container(name, proc, cores, cg)

    def set_cpu(self, container: Container, cores: float) -> None:
        if container.cgroup is None:
            raise RuntimeError(f"container {container.name} has no cgroup")
        container.cgroup.set_cpu_limit(cores)
        container.cores = cores

    def _release(self, container: Container) -> None:
        if container.cgroup is None:
            return
        try:
            self.tree.remove_child(container.cgroup.path.name)
        except cgroups.CgroupError as exc:
            log.error("%s", exc)

    def close(self) -> None:
        self.tree.remove()


def cgroup_unavailable_reason(mounts_path: Path = Path("/proc/self/mounts")) -> str | None:
    """None when the cgroup backend works here; else why not (for logs and test skips)."""
    try:
        mount = cgroups.find_cpu_mount(mounts_path.read_text())
    except OSError as exc:
        return f"cannot read {mounts_path}: {exc.strerror}"
    return cgroups.probe(mount)


def make_controller(kind: str = "auto") -> ContainerController:
    """``cgroup`` (error if impossible), ``threads``, or ``auto`` (cgroup, else threads)."""
    if kind == "threads":
        return ThreadLimitController()
    if kind not in ("auto", "cgroup"):
        raise ConfigError(f"unknown container backend {kind!r}; use auto, cgroup or threads")
    reason = cgroup_unavailable_reason()
    if reason is None:
        mount = cgroups.find_cpu_mount(Path("/proc/self/mounts").read_text())
        assert mount is not None
        return CgroupController(mount)
    if kind == "cgroup":
        raise ConfigError(f"--containers cgroup: {reason}")
    log.warning(
        "CPU quotas cannot be enforced (%s); falling back to thread limits only: "
        "drones share the CPU without kernel-enforced shares",
        reason,
    )
    return ThreadLimitController()
