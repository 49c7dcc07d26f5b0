"""The multi-drone study of the paper's Sec. VIII-D, in the numerical simulator.

N drones share one edge server of lambda cores. Every tau each drone reports its
bandwidth (its own estimate, as in its request headers); the edge's allocation round
(:func:`groundstation.state_sync.plan_round`, the server's own: the allocator, the
quantisation to kernel steps, the default for an unknown bandwidth) turns the reports into
the cores each drone is told (its scheduler's ``s``) and the cores its container really
gets; then every drone's policy picks its action and flies the window with the enforced
cores.

Allocators: ``a3d`` (Algorithm 1), ``nobounds`` (its initialisation only), ``even``
(lambda / N, drones told so), ``agnostic`` (lambda / N enforced, drones told lambda).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from a3d.errors import ConfigError
from a3d.scheduler.policies import Policy
from groundstation.allocator import AllocatorKind
from groundstation.regression import OffloadRegression
from groundstation.state_sync import AllocationPolicy, plan_round
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import DroneSim, SimConfig, WindowResult
from train.scheduler.env import valid_starts
from train.scheduler.policy_config import DEFAULT_EPISODE_S
from train.scheduler.prediction_table import PredictionTable

ALLOCATORS: tuple[str, ...] = tuple(k.value for k in AllocatorKind)


@dataclass
class FleetResult:
    allocator: str
    drones: int
    total_cores: float
    steps: list[list[WindowResult]] = field(default_factory=list)  # [step][drone]

    @property
    def qon(self) -> float:
        """Mean QoN over drones and steps."""
        return float(np.mean([r.qon for row in self.steps for r in row]))

    @property
    def latency_ms_mean(self) -> float:
        lat = [x for row in self.steps for r in row for x in r.latencies_s]
        return float(np.mean(lat) * 1e3) if lat else float("inf")

    @property
    def offload_ratio(self) -> float:
        return float(np.mean([r.offload for row in self.steps for r in row]))


def fly_fleet(
    table: PredictionTable,
    sim: SimConfig,
    policy: Policy,
    traces: Sequence[BandwidthTrace],
    starts: Sequence[int],
    trace_offsets_s: Sequence[float],
    allocator: str,
    total_cores: float,
    regression: OffloadRegression,
    steps: int,
) -> FleetResult:
    """One episode of ``len(traces)`` drones (drone i: trace i, table frame starts[i])."""
    n = len(traces)
    if not (n == len(starts) == len(trace_offsets_s)) or n == 0:
        raise ConfigError("a fleet needs one trace, start frame and trace offset per drone")
    drones = [DroneSim(table, sim) for _ in range(n)]
    for d, t, s, o in zip(drones, traces, starts, trace_offsets_s, strict=True):
        d.reset(s, t, o)
    out = FleetResult(allocator, n, total_cores)
    rounds = AllocationPolicy(AllocatorKind(allocator), total_cores, regression, total_cores)
    ids = [f"d{i}" for i in range(n)]
    for k in range(steps):
        # the bandwidth each drone reports: its own estimate
        b = [d.observation(0.0).bandwidth_mbit_s for d in drones]
        allocs = plan_round(ids, b, rounds, k, round(k * sim.window_s * 1e9))
        row = []
        for d, a in zip(drones, allocs, strict=True):
            action = policy.act(d.observation(a.allocated_cores))
            row.append(d.step(action.index, a.enforced_cores))
        out.steps.append(row)
    return out


def fleet_study(
    table: PredictionTable,
    sim: SimConfig,
    policy: Policy,
    traces: Sequence[BandwidthTrace],
    drones: int,
    total_cores: float,
    allocator: str,
    regression: OffloadRegression,
    episodes: int = 3,
    episode_s: float = DEFAULT_EPISODE_S,
    split: str = "eval",
) -> FleetResult:
    """``episodes`` fleet episodes of ``drones`` drones, deterministic, pooled.

    Drone i flies trace ``i mod len(traces)`` (later laps of the list start further into
    the trace) on the table's eval flights, each drone at its own start frame.
    """
    if allocator not in ALLOCATORS:
        raise ConfigError(f"unknown allocator {allocator!r}; known: {', '.join(ALLOCATORS)}")
    ranges = valid_starts(table, table.flights(split), episode_s, sim.window_s)
    if not ranges:
        raise ConfigError(f"no {split!r} flight in the table is long enough for {episode_s:g} s")
    n_steps = round(episode_s / sim.window_s)
    total = FleetResult(allocator, drones, total_cores)
    for e in range(episodes):
        ts, ss, os_ = [], [], []
        for i in range(drones):
            ts.append(traces[i % len(traces)])
            os_.append((e * episode_s + (i // len(traces)) * 37.0) % ts[-1].period_s)
            a, b = ranges[(e + i) % len(ranges)]
            # drone i of episode e starts at the same frame whatever the cores, the fleet
            # size or the allocator: the study's points differ only in what they vary
            ss.append(int(np.random.default_rng([e, i]).integers(a, b + 1)))
        r = fly_fleet(table, sim, policy, ts, ss, os_, allocator, total_cores, regression, n_steps)
        total.steps.extend(r.steps)
    return total
