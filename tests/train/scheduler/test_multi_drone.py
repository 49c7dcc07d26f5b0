"""The multi-drone study: the allocator's shares reach the drones as the paper describes."""

from __future__ import annotations

import pytest

from a3d.scheduler.actions import Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.observation import SchedulerObservation
from a3d.scheduler.policies import DynamicPolicy
from groundstation.regression import OffloadRegression
from sim.traces import heldout_traces
from train.scheduler.drone_sim import SimConfig
from train.scheduler.multi_drone import fleet_study, fly_fleet
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.synthetic_table import make_synthetic_table


@pytest.fixture(scope="module")
def table() -> PredictionTable:
    return make_synthetic_table(seed=5, flights=4, duration_s=130.0, eval_flights=2)


REG = OffloadRegression(0.35, 0.24)


class Recording(DynamicPolicy):
    """Dynamic, remembering the edge cores it was told."""

    def __init__(self) -> None:
        super().__init__(LatencyModel.default(), 40_000)
        self.told: list[float] = []

    def act(self, observation: SchedulerObservation) -> Action:
        self.told.append(observation.edge_cores)
        return super().act(observation)


def test_agnostic_drones_believe_they_own_the_edge(table: PredictionTable) -> None:
    sim = SimConfig.default()
    traces = heldout_traces()[:4]
    lo, _ = table.flight_frames(table.flights("eval")[0])
    starts = [lo + 100 + 10 * i for i in range(4)]
    for kind, told, enforced in (("agnostic", 8.0, 2.0), ("even", 2.0, 2.0)):
        pol = Recording()
        r = fly_fleet(table, sim, pol, traces, starts, [0.0] * 4, kind, 8.0, REG, steps=3)
        assert set(pol.told) == {told}
        assert {res.edge_cores for row in r.steps for res in row} == {enforced}


def test_a3d_allocation_respects_the_pool_and_bounds(table: PredictionTable) -> None:
    sim = SimConfig.default()
    traces = heldout_traces()
    lo, _ = table.flight_frames(table.flights("eval")[0])
    r = fly_fleet(
        table,
        sim,
        Recording(),
        traces,
        [lo + 100 + 7 * i for i in range(8)],
        [0.0] * 8,
        "a3d",
        6.0,
        REG,
        steps=4,
    )
    for row in r.steps:
        shares = [res.edge_cores for res in row]
        assert sum(shares) <= 6.0 + 1e-9
        # after the bounded phase every share is 0 or within [l, h] = [0.8, 4]
        assert all(s == 0.0 or 0.8 - 1e-9 <= s <= 4.0 + 1e-9 for s in shares)


def test_fleet_study_is_deterministic_and_shares_scenarios(table: PredictionTable) -> None:
    sim = SimConfig.default()
    traces = heldout_traces()
    a = fleet_study(table, sim, Recording(), traces, 3, 6.0, "nobounds", REG, episodes=1)
    b = fleet_study(table, sim, Recording(), traces, 3, 6.0, "nobounds", REG, episodes=1)
    assert a.qon == b.qon and a.latency_ms_mean == b.latency_ms_mean
    assert 0.0 <= a.qon <= 1.0 and 0.0 <= a.offload_ratio <= 1.0
    assert len(a.steps) == 20 and all(len(row) == 3 for row in a.steps)
