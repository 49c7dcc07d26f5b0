"""What a scheduler policy is trained as: its variants and :class:`PolicyTrainConfig`.

Light on imports (no gymnasium, SB3 or torch): ``a3d scheduler train``'s options take
their defaults from here when the parser is built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from a3d.errors import ConfigError
from a3d.qon import WINDOW_S
from a3d.scheduler.observation import Encoding

Reward = Literal["qon", "latency"]

# One episode: the flight a policy is trained and evaluated on, its trace window [s].
DEFAULT_EPISODE_S = 100.0

Algo = Literal["a2c", "dqn", "oracle"]


@dataclass(frozen=True)
class Variant:
    algo: Algo
    encoding: Encoding
    reward: Reward


VARIANTS: dict[str, Variant] = {
    "a3d": Variant("oracle", "eie", "qon"),
    "a3d-noeie": Variant("oracle", "raw", "qon"),
    "a3d-lat": Variant("oracle", "eie", "latency"),
    "a3d-a2c": Variant("a2c", "eie", "qon"),
    "dqn": Variant("dqn", "eie", "qon"),
    "dqn-noeie": Variant("dqn", "raw", "qon"),
}


@dataclass(frozen=True)
class PolicyTrainConfig:
    """How a scheduler policy trains (``a3d scheduler train``; the navigation model's
    is :class:`train.nav.loop.NavTrainConfig`)."""

    variant: str = "a3d"
    timesteps: int = 300_000
    n_envs: int = 8
    seed: int = 0
    eval_every: int = 10_000
    a2c_n_steps: int = 5
    a2c_ent_coef: float = 0.01
    a2c_normalize_advantage: bool = False
    a2c_gae_lambda: float = 1.0
    dqn_learning_rate: float = 5e-4
    dqn_buffer_size: int = 100_000
    dqn_learning_starts: int = 2_000
    dqn_exploration_fraction: float = 0.2
    # the oracle warm start: labelled episodes of the first round and of each DAgger round
    label_episodes: int = 400
    dagger_rounds: int = 1
    dagger_episodes: int = 200
    workers: int = 2  # label collection processes; A2C/DQN: environment processes if > 1

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown variant {self.variant!r}; known: {', '.join(VARIANTS)}")
        if self.timesteps < 1 or self.n_envs < 1 or self.eval_every < 1:
            raise ConfigError("timesteps, n_envs and eval_every must be >= 1")
        if self.label_episodes < 1 or self.dagger_rounds < 0 or self.workers < 1:
            raise ConfigError("label episodes and workers must be >= 1, DAgger rounds >= 0")

    @property
    def progress_total(self) -> int:
        """What ``train``'s ``on_steps`` counts up to: the A2C/DQN timesteps, or the
        windows the oracle recipe labels."""
        if VARIANTS[self.variant].algo != "oracle":
            return self.timesteps
        episodes = self.label_episodes + self.dagger_rounds * self.dagger_episodes
        from train.scheduler.env import EpisodeConfig  # gymnasium: not for --help

        return episodes * round(EpisodeConfig().episode_s / WINDOW_S)
