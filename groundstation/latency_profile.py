"""``a3d edge profile``: inference latency against allocated cores, as a device profile.

The paper's Fig. 12 (left). Each point runs the real serving path: a worker process
started by the container controller under a CPU quota of c cores, fed a back-to-back
stream of JPEG frames over its IPC socket for a fixed time. The latency recorded is the
*mean* inference time of that stream: under CFS bandwidth control a short inference that
finds quota left runs at full speed and one that does not waits for the next period, so
only the mean over many periods reflects the share (a lone frame on an idle container
runs at full speed whatever its quota). Core counts run from ``cores_min`` to this
machine's cores in ``step`` increments with cgroups; whole thread counts without.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import zmq.asyncio

from a3d.device_profile import RESOLUTIONS_PX, EdgeProfile
from a3d.errors import A3DError
from a3d.msgs import OffloadRequest
from a3d.nav.edge_view import encode_gray_jpeg
from a3d.wire import PROTOCOL_VERSION
from groundstation.config import ProfileOutput, ProfileSettings, host_cores
from groundstation.container import (
    ServingContainer,
    Share,
    WorkerCrashed,
    WorkerOptions,
    WorkerUnavailable,
    threads_for,
)
from groundstation.controller import make_controller

log = logging.getLogger(__name__)


def core_grid(cores_min: float, cores_max: float, step: float, fractional: bool) -> list[float]:
    """``cores_min`` .. ``cores_max`` in ``step``s (whole cores only without cgroups)."""
    if not fractional:
        return [float(c) for c in range(1, math.floor(cores_max + 1e-9) + 1)]
    n = math.floor((cores_max - cores_min) / step + 1e-9)
    return [round(cores_min + i * step, 6) for i in range(n + 1)]


def test_frame_jpeg(resolution_px: int, quality: int) -> bytes:
    """A deterministic road-like gray frame (content does not change the model's cost)."""
    rng = np.random.default_rng(resolution_px)
    y, x = np.mgrid[0:resolution_px, 0:resolution_px] / resolution_px
    img = 110 + 60 * np.sin(6 * x + 3 * y) + rng.normal(0, 12, (resolution_px, resolution_px))
    return encode_gray_jpeg(np.clip(img, 0, 255).astype(np.uint8), quality)


async def _measure_point(
    container: ServingContainer, jpegs: dict[int, bytes], settings: ProfileSettings
) -> dict[int, float]:
    out: dict[int, float] = {}
    for r, jpeg in jpegs.items():
        header = OffloadRequest(
            protocol_version=PROTOCOL_VERSION,
            drone_id="profile",
            resolution_px=r,
            jpeg_quality=settings.jpeg_quality,
            deadline_after_ns=10**10,
        )
        # Warm-up, then a back-to-back stream over many CFS periods.
        for _ in range(3):
            await container.run(header, jpeg, 60.0, 60.0)
        total_ns, runs = 0, 0
        t_end = time.monotonic() + settings.seconds_per_point
        while runs < settings.min_runs or time.monotonic() < t_end:
            reply = await container.run(header, jpeg, 60.0, 60.0)
            if reply.error:
                raise A3DError(f"profiling run failed: {reply.error_detail}")
            total_ns += reply.inference_time_ns
            runs += 1
        out[r] = total_ns / runs / 1e9
    return out


async def measure_profile(settings: ProfileSettings) -> EdgeProfile:
    controller = make_controller(settings.containers)
    machine = host_cores()
    top = settings.cores_max if settings.cores_max is not None else machine
    grid = core_grid(settings.cores_min, top, settings.step, controller.enforces_cpu)
    jpegs = {r: test_frame_jpeg(r, settings.jpeg_quality) for r in RESOLUTIONS_PX}
    ipc_dir = Path(tempfile.mkdtemp(prefix="a3d-edge-profile-"))
    ctx = zmq.asyncio.Context()
    table: dict[int, list[float]] = {r: [] for r in RESOLUTIONS_PX}
    engine = settings.engine
    try:
        for cores in grid:
            share = Share(cores, cores, threads_for(cores, max(1, int(machine))), math.nan)
            container = ServingContainer(
                "profile",
                controller,
                ctx,
                ipc_dir,
                WorkerOptions(engine=engine),
                share,
                os.getpid(),
                time.monotonic_ns,
            )
            container.start()
            try:
                point = await _measure_point(container, jpegs, settings)
            except (WorkerCrashed, WorkerUnavailable) as exc:
                raise A3DError(f"profiling worker at {cores} cores failed: {exc}") from None
            finally:
                await container.stop()
            engine = container.engine  # time the engines once, not at every point
            for r in RESOLUTIONS_PX:
                table[r].append(point[r])
            log.info(
                "%.1f cores: %s",
                cores,
                ", ".join(f"{r}px {point[r] * 1e3:.2f} ms" for r in RESOLUTIONS_PX),
            )
    finally:
        controller.close()
        ctx.term()
        shutil.rmtree(ipc_dir, ignore_errors=True)
    how = (
        f"kernel CPU quotas ({controller.backend}), {settings.step:g}-core steps"
        if controller.enforces_cpu
        else "thread limits only (no writable cgroup cpu controller): whole cores"
    )
    source = (
        f"Measured by `a3d edge profile` on {os.uname().nodename} ({machine:g} cores), "
        f"{engine} engine: mean inference time of a back-to-back stream of JPEG-"
        f"{settings.jpeg_quality} frames for {settings.seconds_per_point:g} s per point, "
        f"through the edge worker under {how}."
    )
    return EdgeProfile(
        settings.name,
        tuple(grid),
        {r: tuple(table[r]) for r in sorted(RESOLUTIONS_PX, reverse=True)},
        source,
    )


def run_profile(settings: ProfileSettings) -> EdgeProfile:
    return asyncio.run(measure_profile(settings))


def write_profile(s: ProfileSettings, o: ProfileOutput) -> None:
    """``a3d edge profile``: measure, check that what is written loads, write (whole; an
    existing file kept unless ``o.overwrite``, checked before the timing), report."""
    import json

    from a3d.device_profile import parse_profile, profile_to_json
    from a3d.safe_output import check_new_output, write_atomic

    check_new_output(o.out, "profile", overwrite=o.overwrite, flag="--out")  # before timing
    prof = run_profile(s)
    data = profile_to_json(prof)
    parse_profile(data, str(o.out))  # what we write must load
    write_atomic(o.out, json.dumps(data, indent=2) + "\n", overwrite=o.overwrite)
    if o.json:
        print(json.dumps({"out": str(o.out), "profile": data}, indent=2))
    else:
        print(f"wrote {o.out}: {len(prof.cores)} core counts x {len(prof.latency_s)} resolutions")
