"""The navigation model on the drone: on a thread of its own, padded to a device profile.

Inference runs on one dedicated thread (ONNX Runtime and TorchScript release the GIL), so
the event loop, and with it the setpoint keeper, never waits behind the model. With an
onboard device profile (e.g. ``up_core``), each inference is padded up to the profile's
latency for its resolution, so a fast desk machine behaves like the drone's computer; the
padding is a wait on a deadline, not CPU.
"""

from __future__ import annotations

import asyncio
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from a3d.device_profile import OnboardProfile
from a3d.nav.engines import NavEngine, NavOutput
from onboard.core.decision_ledger import PROBE_HIGH_PX, PROBE_LOW_PX


@dataclass(frozen=True)
class LocalResult:
    output: NavOutput
    compute_s: float  # what the model took here
    latency_s: float  # what the decision took, padding included


class LocalInference:
    def __init__(self, engine: NavEngine, profile: OnboardProfile | None = None) -> None:
        self.engine = engine
        self.profile = profile
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="nav-model")
        self.busy = False

    def served_px(self, requested_px: int) -> int:
        """The resolution the model runs a request at (``NavEngine.served_px``)."""
        return self.engine.served_px(requested_px)

    def _timed(self, image: npt.NDArray[np.uint8], resolution_px: int) -> tuple[NavOutput, float]:
        t = time.perf_counter()
        out = self.engine.infer(image, resolution_px)
        return out, time.perf_counter() - t

    async def infer(self, image: npt.NDArray[np.uint8], resolution_px: int) -> LocalResult:
        loop = asyncio.get_running_loop()
        start = loop.time()
        self.busy = True
        try:
            out, compute = await loop.run_in_executor(self._pool, self._timed, image, resolution_px)
            if self.profile is not None:
                # A deadline: the device would be done at start + its latency.
                target = start + self.profile.latency(resolution_px)
                wait = target - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
        finally:
            self.busy = False
        return LocalResult(out, compute, loop.time() - start)

    def probe_s(self) -> float:
        """What the complexity probe costs on the profiled computer (0 without a profile:
        then it takes what it takes here)."""
        if self.profile is None:
            return 0.0
        hi, lo = self.served_px(PROBE_HIGH_PX), self.served_px(PROBE_LOW_PX)
        return self.profile.latency(hi) + self.profile.latency(lo)

    async def probe(self, image: npt.NDArray[np.uint8]) -> tuple[NavOutput, NavOutput]:
        """The frame at 448 and at 112 px (as served: a single-resolution weight set runs
        both at its own, and the complexity it gives is 0): the complexity probe, padded
        as two inferences on the profiled computer would take."""
        loop = asyncio.get_running_loop()
        start = loop.time()
        hi, lo = self.served_px(PROBE_HIGH_PX), self.served_px(PROBE_LOW_PX)

        def both() -> tuple[NavOutput, NavOutput]:
            return self.engine.infer(image, hi), self.engine.infer(image, lo)

        out = await loop.run_in_executor(self._pool, both)
        wait = start + self.probe_s() - loop.time()
        if wait > 0:
            await asyncio.sleep(wait)
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self.engine.close()
