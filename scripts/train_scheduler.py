"""Train every scheduler variant the evaluation compares, and ship the policies.

    nice -n 10 .venv/bin/python scripts/train_scheduler.py [--out DIR] [--table PATH]
        [--variants a3d,a3d-noeie,a3d-lat,a3d-a2c,dqn,dqn-noeie] [--hsdpa DIR | --no-real]
        [--timesteps N] [--workers 2] [--no-install]

The whole recipe in one command (re-run it when the prediction table changes): every
variant with the same seed, the shipped prediction table (or ``--table``), the onboard
profile the drones fly (``up_core``) and the training trace mixture: 64 synthetic traces
plus the fit side of the real HSDPA traces (``--hsdpa``, default ``../shared/data/hsdpa``
when it exists; the held-out third is never used) at link scales 0.5, 1 and 2. The numpy
policies of the shipped variants are copied into ``a3d/scheduler/data/``; every
variant's training curve goes to ``docs/figures/data/curve_<variant>.csv`` and the
summaries (wall and CPU time, validation QoN) to ``training_summary.json``, for
``scripts/scheduler_figures.py``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from a3d.scheduler.mlp import SHIPPED_POLICIES, shipped_policy_path
from sim.traces import default_hsdpa_dir, hsdpa_missing_message, load_trace_dir, training_mixture
from train.scheduler.defaults import load_table
from train.scheduler.policy_config import VARIANTS, PolicyTrainConfig
from train.scheduler.rl_training import cpu_seconds, train

ROOT = Path(__file__).resolve().parents[1]
CURVES = ROOT / "docs" / "figures" / "data"
# the shipped variants; dqn-noeie (a training curve only) on request
DEFAULT_VARIANTS = ("a3d", "a3d-noeie", "a3d-lat", "a3d-a2c", "dqn")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timesteps", type=int, default=100_000, help="A2C and DQN steps")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2, help="label collection processes")
    ap.add_argument("--train-traces", type=int, default=64, help="synthetic training traces")
    ap.add_argument("--hsdpa", type=Path, default=default_hsdpa_dir(), help="real traces to mix in")
    ap.add_argument("--no-real", action="store_true", help="synthetic training traces only")
    ap.add_argument("--variants", default=",".join(DEFAULT_VARIANTS))
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts" / "scheduler")
    ap.add_argument("--table", type=Path, help="default: the shipped prediction table")
    ap.add_argument("--no-install", action="store_true", help="do not touch the package")
    ns = ap.parse_args()
    names = [s.strip() for s in ns.variants.split(",") if s.strip()]
    bad = [v for v in names if v not in VARIANTS]
    if bad:
        print(f"unknown variant {bad[0]!r}; known: {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    table = load_table(ns.table)
    if not ns.no_real and (ns.hsdpa is None or not ns.hsdpa.is_dir()):
        # The shipped policies were trained with them: leaving them out silently would
        # train another mixture than the one asked for.
        where = hsdpa_missing_message() if ns.hsdpa is None else f"{ns.hsdpa} is not a folder"
        print(f"{where} (or --no-real for synthetic traces only)", file=sys.stderr)
        return 2
    real = [] if ns.no_real else load_trace_dir(ns.hsdpa)
    traces = training_mixture(ns.train_traces, real)
    print(
        f"training on {len(traces)} traces ({ns.train_traces} synthetic, "
        f"{len(traces) - ns.train_traces} from the fit side of {ns.hsdpa if real else 'none'})",
        flush=True,
    )
    CURVES.mkdir(parents=True, exist_ok=True)
    summaries = {}
    t0, c0 = time.monotonic(), cpu_seconds()
    for v in names:
        cfg = PolicyTrainConfig(
            v, timesteps=ns.timesteps, n_envs=ns.envs, seed=ns.seed, workers=ns.workers
        )

        def show(row: dict[str, float], v: str = v) -> None:
            print(
                f"{v:>10} {row['timesteps']:>8.0f} steps {row['wall_s']:>7.1f} s  "
                f"val {row['val_qon']:.4f}",
                flush=True,
            )

        s = train(cfg, table, traces, ns.out / v, progress=show)
        s["trace_mixture"] = {"synthetic": ns.train_traces, "real": len(traces) - ns.train_traces}
        summaries[v] = s
        print(f"{v}: {s['wall_s']:.0f} s, {s['cpu_s']:.0f} s CPU", flush=True)
        shutil.copyfile(ns.out / v / "curve.csv", CURVES / f"curve_{v}.csv")
        if v in SHIPPED_POLICIES and not ns.no_install:
            dest = shipped_policy_path(v)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(ns.out / v / "policy.npz", dest)
            print(f"installed {dest.relative_to(ROOT)}")
    total = {"wall_s": round(time.monotonic() - t0, 1), "cpu_s": round(cpu_seconds() - c0, 1)}
    print(f"all: {total['wall_s']:.0f} s, {total['cpu_s']:.0f} s CPU")
    # variants trained by an earlier run (e.g. one variant at a time) keep their entries
    path = CURVES / "training_summary.json"
    old = json.loads(path.read_text()) if path.is_file() else {}
    runs = old.get("runs", []) if isinstance(old, dict) else []
    merged = dict(old.get("variants", {}) if isinstance(old, dict) else {}, **summaries)
    out = {"variants": merged, "runs": [*runs, dict(total, variants=names)]}
    path.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
