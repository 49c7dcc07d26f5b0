"""Kernel-enforced shares: two drones with different quotas are served in proportion to
them. The allocator itself picks the quotas from the drones' bandwidths.

Robust to a shared, noisy machine: each drone's CPU use is checked against its quota (the
kernel caps it; noise can only lower it) and the served-request ratio is compared with the
quota ratio within a wide tolerance.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path

import pytest

from groundstation.controller import cgroup_unavailable_reason
from groundstation.state_sync import plan_round
from onboard.io.offload_client import OffloadClient
from tests.groundstation.edge_harness import client, jpeg, offload, running_server, wait_for

REASON = cgroup_unavailable_reason()
pytestmark = [
    pytest.mark.hil,
    pytest.mark.skipif(
        REASON is not None, reason=f"cgroup v1/v2 cpu controller not writable: {REASON}"
    ),
]

# With R(b) = 0.5 + 0.25 ln(b): f = 0.2 and 0.8, so Algorithm 1 on lambda = 0.5 cores
# gives 0.1 and 0.4 cores (a ratio of 4).
REGRESSION = {"intercept": 0.5, "slope": 0.25}
LOW_B, HIGH_B = math.exp(-1.2), math.exp(1.2)  # Mbit/s: the slow link gets the small share
MEASURE_S = 3.0


def test_two_drones_with_different_quotas(tmp_path: Path) -> None:
    reg = tmp_path / "r.json"
    reg.write_text(json.dumps(REGRESSION))

    async def run() -> None:
        # No rate limit in the way: on a fast CPU (AMD EPYC) 0.4 cores serve 448 px
        # back-to-back at more than the default 100 requests/s, and the refusals would
        # hide what is measured here, the kernel's cap.
        async with running_server(
            total_cores=0.5,
            lower_bound=0.1,
            upper_bound=0.5,
            containers="cgroup",
            regression=reg,
            max_rate_hz=10_000.0,
        ) as server:
            expect = plan_round(["slow", "fast"], [LOW_B, HIGH_B], server.policy, 1, 0)
            quota = {a.drone_id: a.enforced_cores for a in expect}
            assert quota == pytest.approx({"slow": 0.1, "fast": 0.4})

            data = jpeg(448, 80)
            async with client(server, "slow") as slow, client(server, "fast") as fast:
                bw = {"slow": LOW_B, "fast": HIGH_B}

                async def until_told(c: OffloadClient) -> None:
                    want = quota[c.config.drone_id]
                    while not math.isclose(c.allocated_cores, want, abs_tol=1e-9):
                        res = await offload(c, data, 448, 30, bw[c.config.drone_id])
                        assert res.ok, res.detail

                await asyncio.wait_for(asyncio.gather(until_told(slow), until_told(fast)), 60)

                async def stream(c: OffloadClient) -> tuple[int, float]:
                    """Back-to-back requests: count, inference CPU s / wall s."""
                    n, cpu_ns = 0, 0
                    t_end = time.monotonic() + MEASURE_S
                    t0 = time.monotonic()
                    while time.monotonic() < t_end:
                        res = await offload(c, data, 448, 30, bw[c.config.drone_id])
                        assert res.ok and res.reply is not None, res.detail
                        assert res.reply.allocation.enforced_cores == quota[c.config.drone_id]
                        n += 1
                        cpu_ns += res.reply.inference_cpu_time_ns
                    return n, cpu_ns / 1e9 / (time.monotonic() - t0)

                (n_s, u_s), (n_f, u_f) = await asyncio.gather(stream(slow), stream(fast))
            # The kernel caps each container at its quota (CPU time per wall time).
            assert u_s <= quota["slow"] * 1.2 + 0.02, (u_s, quota)
            assert u_f <= quota["fast"] * 1.2 + 0.02, (u_f, quota)
            # Throughput follows the quota: back to back, each drone is served in proportion
            # to its share.
            ratio_quota = quota["fast"] / quota["slow"]
            ratio_served = n_f / n_s
            assert ratio_quota / 2 <= ratio_served <= ratio_quota * 2, (ratio_served, ratio_quota)
            # No check on the mean inference time: once one inference (2.6-8 ms of CPU on
            # AMD EPYC) is shorter than the slow share's 10 ms per 100 ms CFS period, a
            # throttle lands inside an inference or between two at random, so that mean's
            # ratio ranged 1.8-8.6x for a 4x quota in fresh-clone CI runs. The kernel's
            # share shows in the CPU caps and the served-request ratio above.
            assert n_f > n_s

    asyncio.run(run())


def test_thread_fallback_serves_without_quotas() -> None:
    async def run() -> None:
        async with running_server(containers="threads") as server, client(server) as c:
            assert server.controller is not None and not server.controller.enforces_cpu
            res = await offload(c, jpeg(), deadline_s=30)
            assert res.ok, res.detail
            await wait_for(lambda: server.stats().controller == "threads")

    asyncio.run(run())
