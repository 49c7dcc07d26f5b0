"""The options of ``a3d scheduler train|eval|traces synth|traces fit``, declared once as
the fields of their settings dataclasses; the defaults are the library's own
(:class:`~train.scheduler.policy_config.PolicyTrainConfig`, the latency model's).

Light on imports: the ``a3d`` parser is built from these classes.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from a3d.options.settings import default_of, option
from a3d.options.types import (
    CORES,
    COUNT,
    COUNT_OR_ZERO,
    NON_NEGATIVE_S,
    POSITIVE,
    POSITIVE_S,
    SEED,
    count,
    input_dir,
    input_file,
    name_or_text_file,
    non_empty,
    output_file,
    output_path,
    parsed_by,
)
from a3d.scheduler.actions import Action
from a3d.scheduler.latency import DEFAULT_EDGE_PROFILE, DEFAULT_ONBOARD_PROFILE, DEFAULT_RTT_S
from train.scheduler.policy_config import DEFAULT_EPISODE_S, PolicyTrainConfig

DEFAULT_OUT = Path("artifacts/scheduler")
EVAL_POLICIES = (
    "a3d",
    "a3d-noeie",
    "a3d-lat",
    "a3d-a2c",
    "dqn",
    "local",
    "offload",
    "dynamic",
    "oracle",
)
# The paper's allocator never gives one drone more than h = 4 cores.
DEFAULT_EVAL_CORES = 4.0
SIM_HARDWARE = "simulated hardware"


def _eval_policies(text: str) -> list[str]:
    """A policy name, or the old ``--policies a,b,c`` comma list: each name checked."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    for name in names:
        if name not in (*EVAL_POLICIES, "fixed"):
            raise argparse.ArgumentTypeError(
                f"unknown policy {name!r}; known: {', '.join(EVAL_POLICIES)}, fixed"
            )
    if not names:
        raise argparse.ArgumentTypeError(f"expected a policy, got {text!r}")
    return names


_eval_policies.__name__ = "policy"


@dataclass(frozen=True, kw_only=True)
class SimSettings:
    """The simulated hardware the policies fly on (``train`` and ``eval``)."""

    table: Path | None = field(
        default=None,
        metadata=option(
            "prediction table .npz (default: the shipped one)",
            type=input_file("prediction table"),
            group=SIM_HARDWARE,
        ),
    )
    onboard_profile: str = field(
        default=DEFAULT_ONBOARD_PROFILE,
        metadata=option(
            "onboard device profile, name or file (the same default as a3d hil run's "
            "--onboard-profile: the computer the shipped policies were trained for)",
            type=name_or_text_file("onboard profile"),
            group=SIM_HARDWARE,
        ),
    )
    edge_profile: str = field(
        default=DEFAULT_EDGE_PROFILE,
        metadata=option(
            "edge device profile, name or file",
            type=name_or_text_file("edge profile"),
            group=SIM_HARDWARE,
        ),
    )
    rtt_s: float = field(
        default=DEFAULT_RTT_S,
        metadata=option(
            "drone-edge round trip besides the image transfer",
            type=NON_NEGATIVE_S,
            group=SIM_HARDWARE,
        ),
    )
    offload_deadline_s: float | None = field(
        default=None,
        metadata=option(
            "an offload later than this falls back to onboard (default: the onboard "
            "latency at the action's resolution, as the onboard executor)",
            aliases=("--deadline-s",),
            type=POSITIVE_S,
            group=SIM_HARDWARE,
        ),
    )

    def sim_config(self) -> Any:
        from train.scheduler.defaults import sim_config

        return sim_config(
            self.onboard_profile, self.edge_profile, self.rtt_s, self.offload_deadline_s
        )


def _recipe(name: str, help_text: str, kind: Any) -> Any:
    """An oracle variant's recipe setting ``name``; None: PolicyTrainConfig's (shown)."""
    shown = default_of(PolicyTrainConfig, name)
    return field(default=None, metadata=option(help_text, type=kind, shown_default=shown))


@dataclass(frozen=True, kw_only=True)
class PolicyTrainSettings:
    variants: tuple[str, ...] = field(
        default=("a3d",),
        metadata=option(
            "a3d, a3d-noeie, a3d-lat, a3d-a2c, dqn, dqn-noeie, or 'all'; repeatable (default: a3d)",
            flag="--variant",
            repeat=True,
            type=non_empty("variant"),
            to_field=tuple,
        ),
    )
    timesteps: int = field(
        default=default_of(PolicyTrainConfig, "timesteps"),
        metadata=option("A2C/DQN steps", type=COUNT),
    )
    envs: int = field(
        default=default_of(PolicyTrainConfig, "n_envs"),
        metadata=option("vectorised environments", type=COUNT),
    )
    seed: int = field(
        default=default_of(PolicyTrainConfig, "seed"),
        metadata=option("training seed", type=SEED),
    )
    label_episodes: int | None = _recipe(
        "label_episodes", "oracle variants: labelled episodes before the first fit", COUNT
    )
    dagger_rounds: int | None = _recipe(
        "dagger_rounds", "oracle variants: refits on the windows the policy reaches", COUNT_OR_ZERO
    )
    dagger_episodes: int | None = _recipe(
        "dagger_episodes", "oracle variants: labelled episodes per DAgger round", COUNT
    )
    workers: int = field(
        default=default_of(PolicyTrainConfig, "workers"),
        metadata=option("label collection processes", type=COUNT),
    )
    train_traces: int = field(
        default=64, metadata=option("number of synthetic training traces", type=COUNT)
    )
    real_traces: Path | None = field(
        default=None,
        metadata=option(
            "add the fit side of these real traces (every third in name order is held "
            "out and never used) at link scales 0.5, 1 and 2 to the synthetic ones",
            type=input_dir("real trace folder"),
        ),
    )
    trace_dir: Path | None = field(
        default=None,
        metadata=option(
            "train on the traces in this folder instead of the mixture",
            aliases=("--traces",),
            type=input_dir("trace folder"),
        ),
    )
    out: Path = field(
        default=DEFAULT_OUT,
        metadata=option("output folder", type=output_path("output folder", folder=True)),
    )
    install: bool = field(
        default=False,
        metadata=option(
            "also copy the numpy policy into the package (a3d/scheduler/data/)", negatable=False
        ),
    )
    quiet: bool = field(
        default=False, metadata=option("no progress bar", short="-q", negatable=False)
    )

    def recipe(self) -> dict[str, Any]:
        """The oracle recipe's settings given (the others: PolicyTrainConfig's)."""
        given = {
            "label_episodes": self.label_episodes,
            "dagger_rounds": self.dagger_rounds,
            "dagger_episodes": self.dagger_episodes,
        }
        return {k: v for k, v in given.items() if v is not None}


@dataclass(frozen=True, kw_only=True)
class PolicyEvalSettings:
    trace_dir: Path | None = field(
        default=None,
        metadata=option(
            "folder of trace files (default: the shipped synthetic held-out set)",
            aliases=("--traces",),
            type=input_dir("trace folder"),
        ),
    )
    policies: tuple[str, ...] = field(
        default=EVAL_POLICIES,
        metadata=option(
            f"a policy to evaluate; repeatable (default: all of {', '.join(EVAL_POLICIES)})",
            flag="--policy",
            aliases=("--policies",),
            repeat=True,
            split=True,
            type=_eval_policies,
            to_field=tuple,
        ),
    )
    policy_dir: Path | None = field(
        default=None,
        metadata=option(
            "take trained policies from DIR/NAME/policy.npz (a train --out) instead of "
            "the shipped ones",
            type=input_dir("policy folder"),
        ),
    )
    action: str | None = field(
        default=None,
        metadata=option(
            "the action of the 'fixed' policy, e.g. 448/edge-q60 or 0..11",
            type=parsed_by(Action.parse, "action"),
        ),
    )
    edge_cores: float = field(
        default=DEFAULT_EVAL_CORES,
        metadata=option("lambda: the edge's cores for the drone", type=CORES),
    )
    episode_s: float = field(
        default=DEFAULT_EPISODE_S, metadata=option("length of an episode", type=POSITIVE_S)
    )
    json: bool = field(
        default=False, metadata=option("print a JSON list of result rows", negatable=False)
    )
    quiet: bool = field(
        default=False, metadata=option("no progress bar", short="-q", negatable=False)
    )


@dataclass(frozen=True, kw_only=True)
class TraceSynthSettings:
    out: Path = field(
        metadata=option("folder to write into", type=output_path("trace folder", folder=True))
    )
    count: int = field(default=1, metadata=option("how many traces", aliases=("-n",), type=COUNT))
    seed: int = field(default=0, metadata=option("first seed", type=SEED))
    scale: float = field(default=1.0, metadata=option("throughput factor", type=POSITIVE))
    duration_s: float = field(
        default=300.0, metadata=option("length of each trace", type=POSITIVE_S)
    )
    model: Path | None = field(
        default=None,
        metadata=option(
            "a fitted model JSON (default: the shipped)",
            type=input_file("trace model", text=True),
        ),
    )
    heldout: bool = field(
        default=False,
        metadata=option("write the evaluation's synthetic held-out set instead", negatable=False),
    )


@dataclass(frozen=True, kw_only=True)
class TraceFitSettings:
    folder: Path = field(
        metadata=option("folder of trace files", positional=True, type=input_dir("trace folder"))
    )
    out: Path = field(metadata=option("model JSON to write", type=output_file("model file")))
    states: int = field(default=8, metadata=option("bandwidth states of the chain", type=count(2)))
    hsdpa_split: bool = field(
        default=False,
        metadata=option(
            "fit on two thirds only, holding every third trace out (as the shipped fit)",
            negatable=False,
        ),
    )
