"""One flight of a study, as a worker (a local process or a Ray task) flies it.

The task and its result cross the process boundary as JSON text, not pickles: a task is
the flight's key, its spec (:func:`studies.grid.spec_dict`) and its log path; the
result is the flight's summary (``a3d hil run --json``) or, when the flight raised, its
error, plus where and how long it flew. A flight that raises is a result, never a crash
of the study.
"""

from __future__ import annotations

import json
import os
import platform
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from studies.grid import spec_from_dict

if TYPE_CHECKING:
    from a3d.nav.engines import NavEngine

# Each worker flies one flight at a time on one core: its model, renderer and BLAS
# must not spread over the cores the other workers fly on.
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}
TRACEBACK_CHARS = 4000

# The worker process's models, one per weight set: loaded (and timed, for the fastest
# runtime per resolution) by the first flight that needs it, lent to every later one.
_ENGINES: dict[str | None, NavEngine] = {}


@dataclass(frozen=True)
class FlightTask:
    key: str
    spec: dict[str, Any]
    log_path: str

    def to_json(self) -> str:
        return json.dumps({"key": self.key, "spec": self.spec, "log_path": self.log_path})

    @staticmethod
    def from_json(text: str) -> FlightTask:
        d = json.loads(text)
        return FlightTask(str(d["key"]), dict(d["spec"]), str(d["log_path"]))


def cpu_model() -> str:
    """The CPU's model name, as ``lscpu | grep 'Model name'`` prints it."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                name, sep, value = line.partition(":")
                if sep and name.strip() == "model name":
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def limit_threads() -> None:
    """One core per worker: set before torch or OpenCV start their thread pools."""
    for k, v in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(k, v)
    import cv2

    cv2.setNumThreads(1)


def worker_engine(weights: str | None) -> NavEngine:
    """This process's model of the weight set ``weights`` (None: the shipped one)."""
    if weights not in _ENGINES:
        from a3d.nav.engines import load_engine
        from sim.flight.world_view import FLIGHT_ENGINE

        _ENGINES[weights] = load_engine(FLIGHT_ENGINE, 1, weights_dir=weights)
    return _ENGINES[weights]


def fly_task(task_json: str) -> str:
    """Fly one task; returns the result row's worker part as JSON."""
    t_enter = time.monotonic()
    limit_threads()
    from sim.flight.virtual_flight import run_virtual_flight

    task = FlightTask.from_json(task_json)
    t0 = time.monotonic()
    t_flight = t0
    result: dict[str, Any]
    try:
        # the flight's own log: a failed or killed try's is replaced
        spec = spec_from_dict(task.spec, log=Path(task.log_path), overwrite=True)
        Path(task.log_path).parent.mkdir(parents=True, exist_ok=True)
        engine = worker_engine(spec.weights)
        t_flight = time.monotonic()
        summary = run_virtual_flight(spec, engine, interruptible=False)
        result = {"status": "ok", "error": None, "summary": json.loads(summary.to_json())}
    except Exception as exc:
        result = {
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc()[-TRACEBACK_CHARS:],
            "summary": None,
        }
    result.update(
        key=task.key,
        # One-off costs of a worker process, 0 from its second flight on:
        import_s=round(t0 - t_enter, 3),  # importing the flight (torch, OpenCV ...)
        engine_load_s=round(t_flight - t0, 3),  # loading and timing the model
        flight_wall_s=round(time.monotonic() - t_flight, 3),
        host=socket.gethostname(),
        pid=os.getpid(),
        cpu=cpu_model(),
    )
    return json.dumps(result)
