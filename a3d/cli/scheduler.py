"""``a3d scheduler ...``: train and evaluate the neural scheduler, make bandwidth traces.

The options are the fields of the settings in :mod:`train.scheduler.settings`; what each
command does is :mod:`train.scheduler.commands`. Heavy imports (torch, SB3, the
simulator) happen inside the handlers so that ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_config_options, add_options, build
from train.scheduler.settings import (
    PolicyEvalSettings,
    PolicyTrainSettings,
    SimSettings,
    TraceFitSettings,
    TraceSynthSettings,
)


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "scheduler",
        help="the neural scheduler: train, evaluate, bandwidth traces",
        description="Train and evaluate the DRL scheduler in the numerical environment.",
    )
    ssub = p.add_subparsers(dest="scheduler_command", metavar="COMMAND", required=True)

    tr = ssub.add_parser(
        "train",
        help="train a scheduler policy in the numerical environment",
        description=(
            "Train one variant (a3d: the oracle's labels, EIE, the QoN reward; a3d-noeie; "
            "a3d-lat: latency reward; a3d-a2c: the paper's A2C; dqn; dqn-noeie) on the "
            "training trace mixture. Writes the numpy policy, the training curve and a "
            "summary (and SB3's model) to OUT/VARIANT/."
        ),
    )
    add_options(tr, PolicyTrainSettings)
    add_options(tr, SimSettings)
    add_config_options(tr, example="timesteps = 100000")
    tr.set_defaults(func=_train)

    ev = ssub.add_parser(
        "eval",
        help="QoN, latency and offload ratio of each policy on each trace",
        description=(
            "Fly every policy on the same scenarios of every trace (held-out flights of the "
            "prediction table, consecutive 100 s windows of the trace) and report per trace "
            "and policy the QoN, mean and p95 end-to-end latency and offloading ratio."
        ),
    )
    add_options(ev, PolicyEvalSettings)
    add_options(ev, SimSettings)
    add_config_options(ev, example="edge_cores = 2.0")
    ev.set_defaults(func=_eval)

    tc = ssub.add_parser(
        "traces",
        help="write synthetic traces or fit the trace generator",
        description="Synthetic bandwidth traces: write them, or fit their generator.",
    )
    tsub = tc.add_subparsers(dest="traces_command", metavar="COMMAND", required=True)
    sy = tsub.add_parser(
        "synth",
        help="write seeded synthetic traces (two-column format)",
        description="Write synthetic traces from the shipped HSDPA fit (or --model).",
    )
    add_options(sy, TraceSynthSettings)
    sy.set_defaults(func=_synth)
    fi = tsub.add_parser(
        "fit",
        help="fit the Markov-modulated generator to a folder of traces",
        description="Fit the generator to the traces in a folder (both formats).",
    )
    add_options(fi, TraceFitSettings)
    fi.set_defaults(func=_fit)


def _train(ns: argparse.Namespace) -> int:
    from train.scheduler.commands import train_policies

    train_policies(build(PolicyTrainSettings, ns), build(SimSettings, ns))
    return 0


def _eval(ns: argparse.Namespace) -> int:
    from train.scheduler.commands import evaluate_policies

    evaluate_policies(build(PolicyEvalSettings, ns), build(SimSettings, ns))
    return 0


def _synth(ns: argparse.Namespace) -> int:
    from train.scheduler.commands import synth_traces

    synth_traces(build(TraceSynthSettings, ns))
    return 0


def _fit(ns: argparse.Namespace) -> int:
    from train.scheduler.commands import fit_traces

    fit_traces(build(TraceFitSettings, ns))
    return 0
