"""The onboard scheduler runtime: tau windows on absolute deadlines, the state it builds."""

from __future__ import annotations

import math

import pytest

from a3d import msgs
from a3d.scheduler.actions import LOCAL_448, OFFLOAD_448_Q95, Action
from a3d.scheduler.observation import SchedulerObservation
from a3d.scheduler.policies import make_policy
from onboard.core.scheduler_runtime import SchedulerRuntime

S = 1_000_000_000


class Recorder:
    """A policy that offloads once it has seen a bandwidth, and records what it saw."""

    name = "recorder"

    def __init__(self) -> None:
        self.seen: list[SchedulerObservation] = []

    def act(self, observation: SchedulerObservation) -> Action:
        self.seen.append(observation)
        return OFFLOAD_448_Q95 if observation.bandwidth_mbit_s > 0 else LOCAL_448


def test_windows_run_on_absolute_deadlines() -> None:
    rt = SchedulerRuntime(make_policy("local"), tau_s=5.0)
    assert rt.due(0)
    first = rt.step(0)
    assert first.action == LOCAL_448 and first.action_msg.policy == "local"
    assert first.action_msg.location == msgs.Location.LOCATION_ONBOARD
    assert not rt.due(4 * S) and rt.due(5 * S)
    rt.step(int(5.3 * S))  # a late step...
    assert rt.next_step_ns() == 10 * S  # ...does not shift the next deadline
    rt.step(int(23 * S))  # missed several windows: the next is still on the grid
    assert rt.next_step_ns() == 25 * S


def test_state_is_built_from_what_was_measured() -> None:
    pol = Recorder()
    rt = SchedulerRuntime(pol, tau_s=5.0)
    step0 = rt.step(0)
    assert math.isnan(step0.state.complexity) and math.isnan(step0.state.bandwidth_mbit_s)
    assert step0.action == LOCAL_448
    for th, p in ((0.0, 0.0), (0.2, 1.0)):
        rt.on_decision(th, p)
    rt.on_complexity(0.42)
    rt.on_allocation(3.5)
    rt.bandwidth.on_transfer(125_000, 0.5, 0.0, 4 * S)  # 2 Mbit/s
    step1 = rt.step(5 * S)
    obs = pol.seen[-1]
    assert obs.dynamics == pytest.approx(0.1 + 0.09 * 0.5)
    assert obs.complexity == pytest.approx(0.42)
    assert obs.edge_cores == 3.5
    assert obs.bandwidth_mbit_s == pytest.approx(2.0)
    assert (obs.steering_rad, obs.collision_prob) == (0.2, 1.0)
    assert step1.action == OFFLOAD_448_Q95
    assert step1.state.edge_cores == 3.5 and step1.state.timestamp_ns == 5 * S
    # an empty window keeps the last dynamics instead of forgetting it
    rt.step(10 * S)
    assert pol.seen[-1].dynamics == pytest.approx(0.145)


def test_bad_tau() -> None:
    with pytest.raises(ValueError, match="tau"):
        SchedulerRuntime(make_policy("local"), tau_s=0)


def test_memory_of_the_windows_before() -> None:
    """Encoder v3's history: the estimate at the previous window starts, the age of its
    newest sample, and the last window's action, decisions and returned transfers."""
    pol = Recorder()
    rt = SchedulerRuntime(pol, tau_s=5.0)
    rt.step(0)
    first = pol.seen[-1]
    assert first.bandwidth_history_mbit_s == ()  # no window before the first
    assert (first.last_action, first.last_decisions, first.last_transfers) == (-1, -1, -1)
    for _ in range(3):
        rt.on_decision(0.1, 0.0)
    rt.bandwidth.on_transfer(125_000, 0.5, 0.0, 3 * S)  # 2 Mbit/s, known at 3 s
    rt.step(5 * S)
    obs = pol.seen[-1]
    assert math.isnan(obs.bandwidth_history_mbit_s[0])  # nothing was known at 0 s
    assert obs.link_age_s == pytest.approx(2.0)
    assert (obs.last_action, obs.last_decisions, obs.last_transfers) == (LOCAL_448.index, 3, 1)
    rt.step(10 * S)  # an empty window: the estimate of 5 s ago is history now
    obs = pol.seen[-1]
    assert obs.bandwidth_history_mbit_s[0] == pytest.approx(2.0)
    assert len(obs.bandwidth_history_mbit_s) == 2
    assert (obs.last_action, obs.last_decisions, obs.last_transfers) == (
        OFFLOAD_448_Q95.index,
        0,
        0,
    )
    assert obs.link_age_s == pytest.approx(7.0)
    for t in (15, 20):
        rt.step(t * S)
    assert len(pol.seen[-1].bandwidth_history_mbit_s) == 2  # HISTORY_DEPTH
