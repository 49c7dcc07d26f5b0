"""Allocation rounds as the drones are told them, and the PUB framing both ends share."""

from __future__ import annotations

import math

import pytest

from a3d.msgs import EdgeAllocation
from a3d.wire import allocation_prefix
from groundstation.allocator import AllocatorKind
from groundstation.regression import OffloadRegression
from groundstation.state_sync import AllocationPolicy, allocation_frame, plan_round

REG = OffloadRegression(0.35, 0.24)


def policy(kind: AllocatorKind, total: float = 12.0, host: float = 12.0) -> AllocationPolicy:
    return AllocationPolicy(kind, total, REG, host)


def test_round_is_quantised_and_labelled() -> None:
    plans = plan_round(["a", "b", "c"], [20.0, 2.0, math.nan], policy(AllocatorKind.A3D), 4, 99)
    assert [p.drone_id for p in plans] == ["a", "b", "c"]
    assert sum(p.enforced_cores for p in plans) <= 12.0 + 1e-9
    for p in plans:
        assert p.epoch == 4 and p.timestamp_ns == 99 and p.allocator == "a3d"
        assert p.allocated_cores == p.enforced_cores
        assert round(p.enforced_cores * 10) == pytest.approx(p.enforced_cores * 10)
    assert math.isnan(plans[2].bandwidth_mbit_s)  # unknown stays unknown in the message
    assert plans[2].enforced_cores > 0  # ... and was allocated at the default bandwidth


def test_agnostic_tells_lambda_and_enforces_an_even_split() -> None:
    plans = plan_round(["a", "b", "c"], [1.0, 5.0, 20.0], policy(AllocatorKind.AGNOSTIC), 1, 0)
    assert [p.allocated_cores for p in plans] == [12.0] * 3
    assert [p.enforced_cores for p in plans] == [4.0] * 3


def test_lambda_beyond_the_host_scales_the_kernel_share() -> None:
    p = policy(AllocatorKind.EVEN, total=12.0, host=2.0)
    assert p.host_scale == pytest.approx(1 / 6)
    assert p.host_share(6.0) == pytest.approx(1.0)
    assert policy(AllocatorKind.EVEN, 1.0, 2.0).host_scale == 1.0


def test_a_drone_subscription_matches_only_its_own_allocation() -> None:
    alloc = EdgeAllocation(drone_id="drone-7", allocated_cores=2.5, epoch=3)
    frame = allocation_frame(alloc)
    prefix = allocation_prefix("drone-7")
    assert frame.startswith(prefix)
    assert not frame.startswith(allocation_prefix("drone-"))
    got = EdgeAllocation()
    got.ParseFromString(frame[len(prefix) :])
    assert got == alloc


def test_counters_of_departed_drones_are_bounded() -> None:
    from groundstation.stats import EdgeCounters

    c = EdgeCounters()
    for i in range(10):
        c.drone(f"d{i}").served = i
    c.forget({"d0", "d9"}, keep=4)
    assert set(c.drones) == {"d0", "d7", "d8", "d9"}  # the active ones and the newest gone
