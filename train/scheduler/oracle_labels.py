"""Full-information labels: each window flown under all 12 actions from the drone's state.

A window's outcome depends only on its own action and what the drone knows at its start
(:mod:`train.scheduler.drone_sim`), so the simulator can fly every action of a window from the same
state, as the oracle does, and tell what each would have scored. A training episode is
drawn like the Gymnasium environment's (:class:`train.scheduler.env.SchedulerEnv`: a random
stretch of a training flight, a random window of a training trace, an edge allocation of
0 to 12 cores redrawn now and then); the drone then flies on under a *behaviour* action
per window (the oracle's choice, a random one, or a given policy's), and each window
gives one row: the state the drone observed (both encodings), the QoN and mean latency of
all 12 actions, and the oracle's choice.

These rows are the warm start of the learned scheduler (:mod:`train.scheduler.warm_start`):
a regression of every action's QoN on the causal state, whose argmax is the policy.
Collection runs in worker processes (each with its own simulator), deterministic per seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from a3d.scheduler.actions import N_ACTIONS
from a3d.scheduler.mlp import MLPPolicy
from a3d.scheduler.observation import OBS_DIM, encode
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import DroneSim, SimConfig, WindowResult
from train.scheduler.env import EpisodeConfig, sample_cores, valid_starts
from train.scheduler.prediction_table import PredictionTable


@dataclass(frozen=True)
class Behaviour:
    """How the drone flies on between labelled windows: per window, the oracle's choice
    with probability ``oracle``, a uniformly random action with ``random``, else the
    ``policy``'s (the oracle's when there is none)."""

    oracle: float = 0.5
    random: float = 0.2
    policy: MLPPolicy | None = None


@dataclass
class WindowLabels:
    """One row per labelled window."""

    obs_eie: npt.NDArray[np.float32]  # (n, OBS_DIM)
    obs_raw: npt.NDArray[np.float32]  # (n, OBS_DIM)
    qon: npt.NDArray[np.float32]  # (n, 12): the window's QoN under each action
    latency_s: npt.NDArray[np.float32]  # (n, 12): mean end-to-end latency (window if none)
    oracle: npt.NDArray[np.int64]  # (n,): the oracle's action
    cores: npt.NDArray[np.float32]  # (n,)

    @property
    def n(self) -> int:
        return int(self.qon.shape[0])

    @classmethod
    def concat(cls, parts: Sequence[WindowLabels]) -> WindowLabels:
        return cls(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in cls.__dataclass_fields__)
        )

    def save(self, path: str) -> None:
        np.savez_compressed(path, **{f: getattr(self, f) for f in self.__dataclass_fields__})

    @classmethod
    def load(cls, path: str) -> WindowLabels:
        with np.load(path) as z:
            return cls(*(z[f] for f in cls.__dataclass_fields__))


def _oracle_pick(results: Sequence[WindowResult]) -> int:
    """The oracle's rule (:meth:`DroneSim.best_action`): highest QoN, then lowest latency."""
    best = 0
    for a in range(1, N_ACTIONS):
        r, b = results[a], results[best]
        if r.qon > b.qon or (r.qon == b.qon and r.mean_latency_s < b.mean_latency_s):
            best = a
    return best


def collect(
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    sim: SimConfig,
    episodes: int,
    seed: int,
    behaviour: Behaviour,
    episode: EpisodeConfig | None = None,
) -> WindowLabels:
    """Label ``episodes`` training episodes (one process; see :func:`collect_parallel`)."""
    ep = episode or EpisodeConfig()
    rng = np.random.default_rng([seed, 17])
    starts = valid_starts(table, table.flights(ep.split), ep.episode_s, sim.window_s)
    weights = np.array([b - a + 1 for a, b in starts], dtype=np.float64)
    p_start = weights / weights.sum()
    steps = round(ep.episode_s / sim.window_s)
    drone = DroneSim(table, sim)
    rows_e: list[npt.NDArray[np.float32]] = []
    rows_r: list[npt.NDArray[np.float32]] = []
    qon: list[list[float]] = []
    lat: list[list[float]] = []
    best: list[int] = []
    cores_l: list[float] = []
    for _ in range(episodes):
        a, b = starts[int(rng.choice(len(starts), p=p_start))]
        trace = traces[int(rng.integers(len(traces)))]
        drone.reset(int(rng.integers(a, b + 1)), trace, float(rng.uniform(0.0, trace.period_s)))
        cores = sample_cores(rng, ep)
        for _ in range(steps):
            obs = drone.observation(cores)
            results = [drone.simulate(drone.t_s, k, cores) for k in range(N_ACTIONS)]
            o = _oracle_pick(results)
            rows_e.append(encode(obs, "eie"))
            rows_r.append(encode(obs, "raw"))
            qon.append([r.qon for r in results])
            lat.append([r.mean_latency_s if r.n_decisions else sim.window_s for r in results])
            best.append(o)
            cores_l.append(cores)
            u = rng.random()
            if u < behaviour.oracle:
                act = o
            elif u < behaviour.oracle + behaviour.random:
                act = int(rng.integers(N_ACTIONS))
            elif behaviour.policy is not None:
                act = behaviour.policy.act(obs).index
            else:
                act = o
            drone.advance(results[act])
            if rng.random() < ep.cores_change_prob:
                cores = sample_cores(rng, ep)
    empty = np.zeros((0, OBS_DIM), dtype=np.float32)
    return WindowLabels(
        np.array(rows_e, dtype=np.float32) if rows_e else empty,
        np.array(rows_r, dtype=np.float32) if rows_r else empty,
        np.array(qon, dtype=np.float32).reshape(-1, N_ACTIONS),
        np.array(lat, dtype=np.float32).reshape(-1, N_ACTIONS),
        np.array(best, dtype=np.int64),
        np.array(cores_l, dtype=np.float32),
    )


def _collect_job(args: tuple[object, ...]) -> WindowLabels:
    return collect(*args)  # type: ignore[arg-type]


def collect_parallel(
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    sim: SimConfig,
    episodes: int,
    seed: int,
    behaviour: Behaviour,
    workers: int = 2,
    chunks: int = 8,
    episode: EpisodeConfig | None = None,
) -> WindowLabels:
    """:func:`collect` split into ``chunks`` seeded jobs over ``workers`` processes; the
    rows do not depend on ``workers``."""
    per = [episodes // chunks + (i < episodes % chunks) for i in range(chunks)]
    jobs = [
        (table, traces, sim, n, seed * 1000 + i, behaviour, episode)
        for i, n in enumerate(per)
        if n > 0
    ]
    if workers <= 1:
        parts = [_collect_job(j) for j in jobs]
    else:
        with ProcessPoolExecutor(workers) as pool:
            parts = list(pool.map(_collect_job, jobs))
    return WindowLabels.concat(parts)


def greedy_regret(labels: WindowLabels, actions: npt.NDArray[np.int64]) -> float:
    """Mean QoN the chosen actions lose against each window's oracle."""
    idx = np.arange(labels.n)
    return float(np.mean(labels.qon[idx, labels.oracle] - labels.qon[idx, actions]))


__all__ = ["Behaviour", "WindowLabels", "collect", "collect_parallel", "greedy_regret"]
