"""Reproduce the shipped navigation model: render -> train -> export -> install.

    .venv/bin/python scripts/train_model.py [--install] [--out artifacts/nav_model]
        [--data artifacts/nav_dataset] [--epochs N --steps-per-epoch N]

1. Trains with the default :class:`a3d.nav.training.TrainConfig` (seed 0, 2 threads) at
   a lowered CPU priority, since the machine may be shared: on frames rendered as
   training goes from the default training routes (``a3d model train`` without
   ``--data``; nothing is stored), or on the shards of ``--data`` (made with
   ``a3d model dataset``).
2. Writes curves and the weight set to ``--out``.
3. With ``--install``, copies the weight set into ``a3d/nav/weights/`` (what the package
   ships) and the training curve to ``docs/model_training_curve.png``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from dataclasses import replace
from pathlib import Path

from a3d.nav.artifacts import MANIFEST_NAME, load_weight_set
from a3d.nav.curves import CURVE_PNG
from a3d.nav.pipeline import train_and_export
from hil.model_cli import (
    DEFAULT_CURVY_ROUTES,
    DEFAULT_TRAIN_DIR,
    DEFAULT_TRAIN_ROUTES,
    DEFAULT_VAL_FRAMES,
    DEFAULT_VAL_ROUTES,
    train_config,
    train_rendered,
)

REPO = Path(__file__).resolve().parent.parent
PACKAGE_WEIGHTS = REPO / "a3d" / "nav" / "weights"
DOCS_CURVE = REPO / "docs" / "model_training_curve.png"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", type=Path, help="train on these shards instead of rendering")
    ap.add_argument("--out", type=Path, default=DEFAULT_TRAIN_DIR)
    ap.add_argument("--install", action="store_true", help="copy into the package and docs")
    ap.add_argument("--epochs", type=int)
    ap.add_argument("--steps-per-epoch", type=int)
    ap.add_argument("--batch-size", type=int)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-routes", type=int, default=DEFAULT_TRAIN_ROUTES)
    ap.add_argument("--curvy-routes", type=int, default=DEFAULT_CURVY_ROUTES)
    ap.add_argument("--val-routes", type=int, default=DEFAULT_VAL_ROUTES)
    ap.add_argument("--val-frames", type=int, default=DEFAULT_VAL_FRAMES)
    ap.add_argument("--pool-size", type=int)
    ap.add_argument("--pool-refresh", type=int)
    ap.add_argument(
        "--resolution-weights",
        type=float,
        nargs=3,
        metavar=("W112", "W224", "W448"),
        help="share of batches drawn at 112/224/448 px",
    )
    ap.add_argument(
        "--install-only", action="store_true", help="install the weight set in --out as it is"
    )
    ap.add_argument("--nice", type=int, default=10, help="CPU niceness increment (default 10)")
    args = ap.parse_args(argv)
    if args.nice:
        os.nice(args.nice)
    if args.install_only:
        install(args.out)
        return 0
    cfg = train_config(args)
    if args.resolution_weights:
        cfg = replace(cfg, resolution_weights=tuple(args.resolution_weights))
    if args.data is None:
        train_rendered(cfg, args, args.out)
    else:
        train_and_export(
            cfg,
            sorted((args.data / "train").glob("*.npz")),
            sorted((args.data / "val").glob("*.npz")),
            args.out,
        )
    if args.install:
        install(args.out)
    return 0


def install(out: Path) -> None:
    ws = load_weight_set(out)
    for name in [*ws.manifest["files"], MANIFEST_NAME]:
        shutil.copyfile(out / name, PACKAGE_WEIGHTS / name)
    shutil.copyfile(out / CURVE_PNG, DOCS_CURVE)
    load_weight_set(PACKAGE_WEIGHTS).state_dict_bytes()  # checksum of the installed copy
    print(f"installed {ws.describe()} into {PACKAGE_WEIGHTS}, curve into {DOCS_CURVE}")


if __name__ == "__main__":
    sys.exit(main())
