"""Where a study's flights run: local worker processes, or tasks on a Ray cluster.

Both executors take the flights as :class:`FlightTask` s and yield events as they go: a
flight handed to a worker (:class:`Started`) and a flight's result (:class:`Finished`).
Each keeps exactly as many flights in the air as it has worker slots, so "running" is
what runs, and a flight's round trip (hand-over to result) minus its own wall time is
the executor's overhead for it.

* :class:`LocalExecutor`: ``workers`` processes started with *spawn* (a fresh interpreter,
  no forked torch or OpenCV state), each flying one flight at a time on one thread with
  its own model. A worker that dies (killed, out of memory, a segfault) fails only the
  flight it was flying; a new worker takes its place.
* :class:`RayExecutor`: each flight a Ray task (1 CPU, no retries) on an existing cluster
  (``ray start --head`` on one machine, ``ray start --address`` on the others, the
  project installed on every node). Ray is imported here only, when it is asked for.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import multiprocessing.connection as mpc
import signal
import time
from collections import deque
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from a3d.errors import ConfigError
from a3d.extras import install_hint
from studies.worker import FlightTask, fly_task


@dataclass(frozen=True)
class Started:
    key: str
    where: str  # "pid N" of a local worker, "ray" for a Ray task


@dataclass(frozen=True)
class Finished:
    key: str
    result: dict[str, Any]  # the worker's result (studies.worker.fly_task)
    round_trip_s: float  # from hand-over to result, as the driver sees it


ExecutorEvent = Started | Finished


class Executor(Protocol):
    name: str

    def run(self, tasks: Sequence[FlightTask]) -> Generator[ExecutorEvent, None, None]: ...


def died_result(task: FlightTask, why: str) -> dict[str, Any]:
    """The result of a flight whose worker died under it."""
    return {"key": task.key, "status": "failed", "error": why, "summary": None}


def _worker_main(conn: mpc.Connection) -> None:
    """A local worker: fly each task it is sent until it is sent an empty message."""
    from hil.scenario.processes import _die_with_parent
    from studies.worker import limit_threads

    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's: it stops us
    limit_threads()
    while True:
        try:
            text = conn.recv_bytes()
        except (EOFError, KeyboardInterrupt):
            return
        if not text:
            return
        conn.send_bytes(fly_task(text.decode()).encode())


@dataclass
class _Worker:
    process: Any  # multiprocessing.context.SpawnProcess
    conn: mpc.Connection
    task: FlightTask | None = None
    handed_s: float = 0.0


@dataclass
class LocalExecutor:
    workers: int
    name: str = "local"
    _ctx: Any = field(default_factory=lambda: mp.get_context("spawn"))

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        p = self._ctx.Process(target=_worker_main, args=(child,), daemon=True, name="a3d-study")
        p.start()
        child.close()
        return _Worker(p, parent)

    def run(self, tasks: Sequence[FlightTask]) -> Generator[ExecutorEvent, None, None]:
        queue = deque(tasks)
        pool = [self._spawn() for _ in range(min(self.workers, len(queue)))]
        dead: list[int] = []
        try:
            while True:
                for i, w in enumerate(pool):
                    if w.task is None and queue:
                        if not w.process.is_alive():  # died idle (killed from outside)
                            w.conn.close()
                            pool[i] = w = self._spawn()
                        w.task, w.handed_s = queue.popleft(), time.monotonic()
                        w.conn.send_bytes(w.task.to_json().encode())
                        yield Started(w.task.key, f"pid {w.process.pid}")
                busy = [w for w in pool if w.task is not None]
                if not busy:
                    return
                mpc.wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
                for i, w in enumerate(pool):
                    if w.task is None:
                        continue
                    task, handed = w.task, w.handed_s
                    if w.conn.poll():
                        try:
                            text = w.conn.recv_bytes()
                        except (EOFError, OSError):
                            pass  # it died: below
                        else:
                            w.task = None
                            yield Finished(
                                task.key, _json(text.decode()), time.monotonic() - handed
                            )
                            continue
                    if w.process.is_alive():
                        continue
                    w.process.join()
                    why = f"the worker process died (exit code {w.process.exitcode})"
                    yield Finished(task.key, died_result(task, why), time.monotonic() - handed)
                    w.conn.close()
                    w.task = None
                    dead.append(i)
                for i in reversed(dead):  # a new worker while flights are left
                    if queue:
                        pool[i] = self._spawn()
                    else:
                        del pool[i]
                dead.clear()
        finally:
            for w in pool:
                if w.task is None and w.process.is_alive():
                    with contextlib.suppress(OSError):
                        w.conn.send_bytes(b"")
                else:
                    w.process.terminate()  # a flight in the air: the study resumes it
            for w in pool:
                w.process.join(10.0)
                if w.process.is_alive():
                    w.process.kill()
                    w.process.join()
                w.conn.close()


def _json(text: str) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(text)
    return out


def parse_ray_address(address: str) -> str:
    host, sep, port = address.rpartition(":")
    if not (sep and host and port.isdigit()):
        raise ConfigError(f"--ray-address must be HOST:PORT, got {address!r}")
    return address


@dataclass
class RayExecutor:
    address: str
    name: str = "ray"

    def _connect(self) -> Any:
        try:
            import ray
        except ImportError:
            raise ConfigError(
                f"--executor ray needs Ray: {install_hint('ray')} on every node"
            ) from None
        try:
            ray.init(address=parse_ray_address(self.address), log_to_driver=False)
        except ConnectionError as exc:
            raise ConfigError(
                f"no Ray cluster at {self.address} (start one with `ray start --head "
                f"--port PORT`): {exc}"
            ) from None
        return ray

    def run(self, tasks: Sequence[FlightTask]) -> Generator[ExecutorEvent, None, None]:
        ray = self._connect()
        remote = ray.remote(num_cpus=1, max_retries=0)(fly_task)
        slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        queue = deque(tasks)
        in_air: dict[Any, tuple[FlightTask, float]] = {}
        try:
            while queue or in_air:
                while queue and len(in_air) < slots:
                    task = queue.popleft()
                    in_air[remote.remote(task.to_json())] = (task, time.monotonic())
                    yield Started(task.key, "ray")
                done, _ = ray.wait(list(in_air), num_returns=1)
                for ref in done:
                    task, handed = in_air.pop(ref)
                    try:
                        result = _json(ray.get(ref))
                    except ray.exceptions.RayError as exc:
                        why = f"the Ray task failed: {type(exc).__name__}: {exc}"
                        result = died_result(task, why[:2000])
                    yield Finished(task.key, result, time.monotonic() - handed)
        finally:
            for ref in in_air:
                ray.cancel(ref, force=True)
            ray.shutdown()


def make_executor(kind: str, workers: int | None, ray_address: str | None) -> Executor:
    import os

    if kind == "local":
        if ray_address:
            raise ConfigError("--ray-address needs --executor ray")
        n = workers if workers is not None else len(os.sched_getaffinity(0))
        return LocalExecutor(n)
    if kind == "ray":
        if not ray_address:
            raise ConfigError("--executor ray needs --ray-address HOST:PORT of a running cluster")
        if workers is not None:
            raise ConfigError(
                "--workers is for --executor local: Ray runs a flight per cluster CPU"
            )
        parse_ray_address(ray_address)
        from a3d.extras import missing

        if why := missing("ray"):  # now, before the results folder is made
            raise ConfigError(f"--executor ray needs Ray: {why} on every node")
        return RayExecutor(ray_address)
    raise ConfigError(f"--executor must be local or ray, got {kind!r}")
