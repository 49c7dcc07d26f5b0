"""Train every scheduler variant the evaluation compares, and ship the policies.

    nice -n 10 .venv/bin/python scripts/train_scheduler.py [--timesteps N] [--out DIR]
        [--variants a3d,a3d-noeie,a3d-lat,dqn,dqn-noeie] [--no-install]

Each variant is trained with the same seed, the shipped prediction table and the
synthetic training traces (``a3d scheduler train`` does one variant). The numpy policies
of ``a3d``, ``a3d-noeie``, ``a3d-lat`` and ``dqn`` are copied into
``a3d/scheduler/data/``; every variant's training curve is copied to
``docs/figures/data/curve_<variant>.csv`` for ``scripts/scheduler_figures.py``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from a3d.scheduler.mlp import SHIPPED_POLICIES, shipped_policy_path
from hil.sim_env.defaults import load_table
from hil.sim_env.training import VARIANTS, TrainConfig, train
from hil.traces import training_traces

ROOT = Path(__file__).resolve().parents[1]
CURVES = ROOT / "docs" / "figures" / "data"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timesteps", type=int, default=300_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-traces", type=int, default=64)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts" / "scheduler")
    ap.add_argument("--table", type=Path, help="default: the shipped prediction table")
    ap.add_argument("--no-install", action="store_true", help="do not touch the package")
    ns = ap.parse_args()
    table = load_table(ns.table)
    traces = training_traces(ns.train_traces)
    CURVES.mkdir(parents=True, exist_ok=True)
    summaries = {}
    for v in [s.strip() for s in ns.variants.split(",") if s.strip()]:
        if v not in VARIANTS:
            print(f"unknown variant {v!r}; known: {', '.join(VARIANTS)}", file=sys.stderr)
            return 2
        cfg = TrainConfig(v, timesteps=ns.timesteps, n_envs=ns.envs, seed=ns.seed)

        def show(row: dict[str, float], v: str = v) -> None:
            print(
                f"{v:>10} {row['timesteps']:>8.0f} steps {row['wall_s']:>7.1f} s  "
                f"train {row['train_qon']:.3f}  val {row['val_qon']:.3f}",
                flush=True,
            )

        s = train(cfg, table, traces, ns.out / v, progress=show)
        summaries[v] = s
        shutil.copyfile(ns.out / v / "curve.csv", CURVES / f"curve_{v}.csv")
        if v in SHIPPED_POLICIES and not ns.no_install:
            dest = shipped_policy_path(v)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(ns.out / v / "policy.npz", dest)
            print(f"installed {dest.relative_to(ROOT)}")
    (CURVES / "training_summary.json").write_text(json.dumps(summaries, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
