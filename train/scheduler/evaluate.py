"""Evaluate scheduler policies in the numerical environment, the same way for every one.

For each trace, the scenarios are fixed (no randomness): consecutive ``episode_s``
windows of the trace, each flown on the held-out ("eval") flights of the prediction
table, with a fixed edge allocation. Every policy flies exactly the same scenarios, and
``oracle`` takes the best action per step in hindsight from the state the drone is in
(a step's decisions depend only on its own action; steps share only what the drone knows,
its bandwidth estimate and probes, so the oracle is the greedy per-window optimum; see
:mod:`train.scheduler.drone_sim`). A policy that does not observe EIE's complexity flies without
the complexity probe, as on board; the oracle probes, as the learned policy does.

Per (policy, trace): QoN = mean of the step QoNs; latency mean and p95 over all applied
decisions (end to end); offload ratio = fraction of steps (time) with an edge action.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from a3d.scheduler.policies import Policy, observes_complexity
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import DroneSim, SimConfig, WindowResult
from train.scheduler.env import valid_starts
from train.scheduler.policy_config import DEFAULT_EPISODE_S
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.settings import DEFAULT_EVAL_CORES

ORACLE = "oracle"


@dataclass(frozen=True)
class Scenario:
    trace: BandwidthTrace
    start_frame: int
    trace_offset_s: float
    cores: tuple[float, ...]  # per step


@dataclass
class EpisodeRecord:
    policy: str
    trace: str
    steps: list[WindowResult] = field(default_factory=list)

    @property
    def qon(self) -> float:
        return float(np.mean([s.qon for s in self.steps])) if self.steps else 0.0


def scenarios_for_trace(
    table: PredictionTable,
    trace: BandwidthTrace,
    sim: SimConfig,
    episode_s: float = DEFAULT_EPISODE_S,
    edge_cores: float = DEFAULT_EVAL_CORES,
    split: str = "eval",
) -> list[Scenario]:
    """Windows 0, episode_s, 2 episode_s ... of the trace, each on every eval flight."""
    starts = valid_starts(table, table.flights(split), episode_s, sim.window_s)
    if not starts:
        raise ConfigError(f"no {split!r} flight in the table is long enough for {episode_s:g} s")
    steps = round(episode_s / sim.window_s)
    n_windows = max(1, math.floor(trace.period_s / episode_s + 1e-9))
    frames = round(episode_s * table.fps)
    out = []
    for j in range(n_windows):
        for a, b in starts:
            start = a + (j * frames) % (b - a + 1)
            out.append(Scenario(trace, start, j * episode_s, (edge_cores,) * steps))
    return out


def drone_for(table: PredictionTable, sim: SimConfig, policy: Policy | None) -> DroneSim:
    """The simulated drone a policy flies: it probes complexity only if the policy uses it
    (the oracle stands for the learned policy, which does)."""
    probes = sim.probe_complexity and (policy is None or observes_complexity(policy))
    return DroneSim(table, dataclasses.replace(sim, probe_complexity=probes))


def run_episode(
    sim: DroneSim, scenario: Scenario, policy: Policy | None, name: str
) -> EpisodeRecord:
    """Fly one scenario; ``policy=None`` is the oracle."""
    sim.reset(scenario.start_frame, scenario.trace, scenario.trace_offset_s)
    rec = EpisodeRecord(name, scenario.trace.name)
    for cores in scenario.cores:
        if policy is None:
            _, r = sim.best_action(cores)
            sim.advance(r)
        else:
            action = policy.act(sim.observation(cores))
            r = sim.step(action.index, cores)
        rec.steps.append(r)
    return rec


def summarize(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """The eval row of one (policy, trace): the keys of ``a3d scheduler eval --json``."""
    steps = [s for r in records for s in r.steps]
    lat = np.array([x for s in steps for x in s.latencies_s], dtype=np.float64)
    return {
        "policy": records[0].policy,
        "trace": records[0].trace,
        "qon": float(np.mean([s.qon for s in steps])),
        "latency_ms_mean": float(lat.mean() * 1e3) if lat.size else math.inf,
        "latency_ms_p95": float(np.percentile(lat, 95) * 1e3) if lat.size else math.inf,
        "offload_ratio": float(np.mean([s.offload for s in steps])),
    }


def _fly_trace(
    table: PredictionTable,
    sim: SimConfig,
    pol: Policy | None,
    pname: str,
    scenarios: Sequence[Scenario],
) -> list[EpisodeRecord]:
    drone = drone_for(table, sim, pol)
    return [run_episode(drone, s, pol, pname) for s in scenarios]


def evaluate(
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    policies: Mapping[str, Policy | None],
    sim: SimConfig,
    episode_s: float = DEFAULT_EPISODE_S,
    edge_cores: float = DEFAULT_EVAL_CORES,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], list[EpisodeRecord]]]:
    """Rows (policy-major, then trace) and the episode records behind them;
    ``progress(done, total)`` as episodes end; with ``workers`` > 1 the (policy, trace)
    pairs fly in that many processes (the same rows)."""
    scen = {t.name: scenarios_for_trace(table, t, sim, episode_s, edge_cores) for t in traces}
    jobs = [
        (table, sim, pol, pname, scen[t.name]) for pname, pol in policies.items() for t in traces
    ]
    total = sum(len(j[4]) for j in jobs)
    done = 0
    rows: list[dict[str, Any]] = []
    records: dict[tuple[str, str], list[EpisodeRecord]] = {}

    def account(job: tuple[Any, ...], recs: list[EpisodeRecord]) -> None:
        nonlocal done
        records[(job[3], job[4][0].trace.name)] = recs
        rows.append(summarize(recs))
        done += len(recs)
        if progress is not None:
            progress(done, total)

    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            for job, recs in zip(jobs, pool.map(_fly_trace, *zip(*jobs, strict=True)), strict=True):
                account(job, recs)
    else:
        for job in jobs:
            account(job, _fly_trace(*job))
    return rows, records
