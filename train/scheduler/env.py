"""The numerical training environment (Gymnasium): one step = one scheduler step (tau).

An episode is ``episode_s`` (100 s, the paper's setting) of a random stretch of a
recorded flight, under a random window of a random bandwidth trace, with a random edge
allocation that changes now and then (as the allocator would re-divide the cores).

* observation: the encoded state <c, d, b, s> (``encoding="eie"``) or <theta, p, b, s>
  (``"raw"``, the ablation), see :mod:`a3d.scheduler.observation`;
* action: one of the 12 configurations (:mod:`a3d.scheduler.actions`);
* reward: the window's QoN (``reward="qon"``) or minus its mean end-to-end latency in
  seconds (``"latency"``, the paper's "A3D w/ Lat." ablation; a window without a single
  applied decision counts as one window of latency).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError
from a3d.scheduler.actions import N_ACTIONS
from a3d.scheduler.observation import Encoding, encode, observation_bounds
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import DroneSim, SimConfig, WindowResult
from train.scheduler.policy_config import DEFAULT_EPISODE_S, Reward
from train.scheduler.prediction_table import PredictionTable


@dataclass(frozen=True)
class EpisodeConfig:
    episode_s: float = DEFAULT_EPISODE_S
    split: str = "train"  # which flights of the table
    zero_cores_prob: float = 0.2  # an allocation that gives this drone nothing
    cores_min: float = 0.5
    cores_max: float = 12.0
    cores_change_prob: float = 0.1  # per step: the allocation is drawn anew


def sample_cores(rng: np.random.Generator, cfg: EpisodeConfig) -> float:
    if rng.random() < cfg.zero_cores_prob:
        return 0.0
    return float(math.exp(rng.uniform(math.log(cfg.cores_min), math.log(cfg.cores_max))))


def valid_starts(
    table: PredictionTable, flights: Sequence[int], episode_s: float, window_s: float
) -> list[tuple[int, int]]:
    """Per flight, the [first, last] start frame that leaves room for warm-up and episode."""
    before = math.ceil(window_s * table.fps) + 2
    after = math.ceil(episode_s * table.fps) + 3
    out = []
    for f in flights:
        lo, hi = table.flight_frames(f)
        a, b = lo + before, hi - after
        if b >= a:
            out.append((a, b))
    return out


class SchedulerEnv(gym.Env[npt.NDArray[np.float32], int]):
    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's own API)

    def __init__(
        self,
        table: PredictionTable,
        traces: Sequence[BandwidthTrace],
        sim: SimConfig | None = None,
        episode: EpisodeConfig | None = None,
        encoding: Encoding = "eie",
        reward: Reward = "qon",
    ) -> None:
        super().__init__()
        if not traces:
            raise ConfigError("the environment needs at least one bandwidth trace")
        if reward not in ("qon", "latency"):
            raise ConfigError(f"unknown reward {reward!r}: use 'qon' or 'latency'")
        self.table = table
        self.traces = list(traces)
        self.sim_config = sim or SimConfig.default()
        self.episode = episode or EpisodeConfig()
        self.encoding: Encoding = encoding
        self.reward_kind: Reward = reward
        self.sim = DroneSim(table, self.sim_config)
        flights = table.flights(self.episode.split)
        self._starts = valid_starts(
            table, flights, self.episode.episode_s, self.sim_config.window_s
        )
        if not self._starts:
            raise ConfigError(
                f"no {self.episode.split!r} flight in the table is long enough for a "
                f"{self.episode.episode_s:g} s episode"
            )
        weights = np.array([b - a + 1 for a, b in self._starts], dtype=np.float64)
        self._start_p = weights / weights.sum()
        self.steps_per_episode = round(self.episode.episode_s / self.sim_config.window_s)
        lo, hi = observation_bounds()
        self.observation_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self.action_space = cast("gym.spaces.Space[int]", gym.spaces.Discrete(N_ACTIONS))
        self._cores = 0.0
        self._step = 0

    def _obs(self) -> npt.NDArray[np.float32]:
        return encode(self.sim.observation(self._cores), self.encoding)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        fi = int(rng.choice(len(self._starts), p=self._start_p))
        a, b = self._starts[fi]
        start = int(rng.integers(a, b + 1))
        trace = self.traces[int(rng.integers(len(self.traces)))]
        offset = float(rng.uniform(0.0, trace.period_s))
        self.sim.reset(start, trace, offset)
        self._cores = sample_cores(rng, self.episode)
        self._step = 0
        info = {"trace": trace.name, "start_frame": start, "trace_offset_s": offset}
        return self._obs(), info

    def step(
        self, action: int
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        r = self.sim.step(int(action), self._cores)
        self._step += 1
        if self.rng_change():
            self._cores = sample_cores(self.np_random, self.episode)
        truncated = self._step >= self.steps_per_episode
        return self._obs(), self.reward_of(r), False, truncated, self._info(r)

    def rng_change(self) -> bool:
        return bool(self.np_random.random() < self.episode.cores_change_prob)

    def reward_of(self, r: WindowResult) -> float:
        if self.reward_kind == "qon":
            return r.qon
        return -(r.mean_latency_s if r.n_decisions else self.sim_config.window_s)

    @staticmethod
    def _info(r: WindowResult) -> dict[str, Any]:
        return {
            "qon": r.qon,
            "decisions": r.n_decisions,
            "latency_s_mean": r.mean_latency_s,
            "offload": r.offload,
            "fallbacks": r.fallbacks,
            "edge_cores": r.edge_cores,
        }
