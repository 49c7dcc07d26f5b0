"""Could any scheduler beat the best fixed action? The learnable part of the oracle's gap.

    .venv/bin/python experiments/scripts/causal_headroom.py [--labels FILE] [--episodes 400]
        [--json]

Labels windows as the shipped ``a3d`` recipe's first round does (every window flown under
all 12 actions, on the training trace mixture or a held-out set (``--traces``), the
shipped table and ``up_core``), or
loads ``--labels`` (a :meth:`WindowLabels.save` file; ``--save`` writes one), then prints
per edge size and feature set what a per-state-bin policy gains over the best fixed
action: in-sample (optimistic) and cross-validated (honest); see
:mod:`train.scheduler.headroom`. About half a minute on one core for 400 episodes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from a3d.errors import InputError
from a3d.options.types import COUNT, SEED
from a3d.scheduler.actions import ACTIONS
from sim.traces import (
    default_hsdpa_dir,
    heldout_traces,
    hsdpa_heldout,
    hsdpa_missing_message,
    load_trace_dir,
    training_mixture,
)
from sim.traces.trace import BandwidthTrace
from train.scheduler.defaults import load_table
from train.scheduler.drone_sim import SimConfig
from train.scheduler.headroom import (
    DEFAULT_FEATURE_SETS,
    FEATURES,
    Headroom,
    check_features,
    headroom,
)
from train.scheduler.oracle_labels import WindowLabels, collect_parallel
from train.scheduler.warm_start import FIRST_ROUND_BEHAVIOUR

EDGE_CORES = (1.0, 2.0, 4.0, 8.0)


TRACE_SETS = ("training", "synthetic-heldout", "hsdpa-heldout")


def trace_set(which: str, hsdpa: Path | None) -> list[BandwidthTrace]:
    """The training mixture, or one of the two held-out sets ``a3d scheduler eval`` uses
    (both real-trace sets need the HSDPA traces: no silent synthetic-only stand-in)."""
    if which == "synthetic-heldout":
        return heldout_traces()
    if hsdpa is None:
        raise SystemExit(hsdpa_missing_message())
    real = load_trace_dir(hsdpa) if hsdpa.is_dir() else []
    if not real:
        raise SystemExit(f"{hsdpa}: no HSDPA traces there (give --hsdpa)")
    return training_mixture(64, real) if which == "training" else hsdpa_heldout(real)


def labelled_windows(episodes: int, seed: int, traces: list[BandwidthTrace]) -> WindowLabels:
    # the a3d recipe's first round (SimConfig's default probes EIE's complexity)
    return collect_parallel(
        load_table(None), traces, SimConfig.default(), episodes, seed, FIRST_ROUND_BEHAVIOUR, 1
    )


def _line(h: Headroom) -> str:
    return (
        f"{h.edge_cores:>4g} {'+'.join(h.features):<44} {h.rows:>5} "
        f"{ACTIONS[h.best_fixed_action].label:>13} {h.best_fixed_qon:.4f} "
        f"{100 * h.oracle_gain:+6.2f} {100 * h.in_sample_gain:+6.2f} "
        f"{100 * h.cv_gain:+6.2f} +- {100 * h.cv_gain_sd:.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--labels", type=Path, help="labelled windows to load instead of labelling")
    ap.add_argument("--save", type=Path, help="write the labelled windows here")
    ap.add_argument("--episodes", type=COUNT, default=400, help="episodes to label")
    ap.add_argument("--seed", type=SEED, default=0, help="labelling and cross-validation seed")
    ap.add_argument("--bins", type=COUNT, default=4, help="quantile bins per feature")
    ap.add_argument("--hsdpa", type=Path, default=default_hsdpa_dir(), help="real traces to mix in")
    ap.add_argument(
        "--traces", choices=TRACE_SETS, default="training", help="the traces to label on"
    )
    ap.add_argument(
        "--features",
        action="append",
        help=f"a feature set, comma-separated; repeat (known: {', '.join(FEATURES)})",
    )
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    ns = ap.parse_args(argv)
    sets = [tuple(s.split(",")) for s in ns.features] if ns.features else DEFAULT_FEATURE_SETS
    try:  # before labelling, which takes minutes
        for s in sets:
            check_features(s)
    except InputError as e:
        print(e, file=sys.stderr)
        return 2
    if ns.labels is not None:
        try:
            labels = WindowLabels.load(str(ns.labels))
        except (OSError, KeyError, ValueError) as e:
            print(f"{ns.labels}: not a labelled-windows file ({e})", file=sys.stderr)
            return 2
    else:
        labels = labelled_windows(ns.episodes, ns.seed, trace_set(ns.traces, ns.hsdpa))
    if ns.save is not None:
        labels.save(str(ns.save))
    try:
        rows = [
            headroom(labels, c, s, bins=ns.bins, seed=ns.seed) for c in EDGE_CORES for s in sets
        ]
    except InputError as e:
        print(e, file=sys.stderr)
        return 2
    if ns.json:
        print(json.dumps([dataclasses.asdict(r) for r in rows], indent=1))
        return 0
    print(f"{labels.n} labelled windows; gains in QoN points over the best fixed action")
    print(
        f"{'s':>4} {'features':<44} {'rows':>5} {'best fixed':>13} {'QoN':>6} "
        f"{'oracle':>6} {'in-smp':>6} {'cross-validated':>15}"
    )
    for r in rows:
        print(_line(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
