"""State sync (paper Sec. IV): from the drones' bandwidth reports to what each is told.

Every tau the edge runs the allocator on the latest bandwidth each drone reported in its
request headers, turns the shares into whole kernel steps, and tells every drone its
``EdgeAllocation`` (in each reply, and on the allocation PUB socket). Pure functions.

The PUB framing is the wire contract's (``a3d/wire.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from a3d.msgs import EdgeAllocation
from a3d.wire import STATS_TOPIC, allocation_frame, allocation_prefix, stats_frame
from groundstation.allocator import AllocatorKind, allocate, quantize_shares
from groundstation.defaults import (
    DEFAULT_LOWER_BOUND_CORES,
    DEFAULT_STEP_CORES,
    DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S,
    DEFAULT_UPPER_BOUND_CORES,
)
from groundstation.regression import OffloadRegression


@dataclass(frozen=True)
class AllocationPolicy:
    kind: AllocatorKind
    total_cores: float  # lambda, in the cores the drones are told about
    regression: OffloadRegression
    host_cores: float  # the CPU this machine can give the containers
    upper_bound: float = DEFAULT_UPPER_BOUND_CORES
    lower_bound: float = DEFAULT_LOWER_BOUND_CORES
    step_cores: float = DEFAULT_STEP_CORES
    unknown_bandwidth_mbit_s: float = DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S
    cap_surplus: bool = True

    @property
    def host_scale(self) -> float:
        """Host cores per allocated core: < 1 when lambda is more than this machine has
        (a desk standing in for the paper's 12-core workstation with a device profile)."""
        return min(1.0, self.host_cores / self.total_cores) if self.total_cores > 0 else 1.0

    def host_share(self, enforced_cores: float) -> float:
        return enforced_cores * self.host_scale


def plan_round(
    drone_ids: Sequence[str],
    bandwidths_mbit_s: Sequence[float],
    policy: AllocationPolicy,
    epoch: int,
    now_ns: int,
) -> list[EdgeAllocation]:
    """One allocation round for the drones in join order (ties go to the earlier ones)."""
    reported = np.asarray(bandwidths_mbit_s, dtype=float)
    known = np.isfinite(reported) & (reported >= 0)
    b = np.where(known, reported, policy.unknown_bandwidth_mbit_s)
    alloc = allocate(
        policy.kind,
        b,
        policy.regression,
        policy.total_cores,
        policy.upper_bound,
        policy.lower_bound,
        cap_surplus=policy.cap_surplus,
    )
    cap = policy.upper_bound if policy.kind is AllocatorKind.A3D else math.inf
    enforced = quantize_shares(alloc.enforced_cores, policy.total_cores, policy.step_cores, cap)
    told = alloc.told_cores if policy.kind is AllocatorKind.AGNOSTIC else enforced
    return [
        EdgeAllocation(
            timestamp_ns=now_ns,
            drone_id=d,
            allocated_cores=float(told[i]),
            enforced_cores=float(enforced[i]),
            total_cores=policy.total_cores,
            allocator=policy.kind.value,
            epoch=epoch,
            bandwidth_mbit_s=float(reported[i]),
        )
        for i, d in enumerate(drone_ids)
    ]


__all__ = [
    "STATS_TOPIC",
    "AllocationPolicy",
    "allocation_frame",
    "allocation_prefix",
    "plan_round",
    "stats_frame",
]
