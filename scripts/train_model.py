"""Reproduce the shipped navigation model: the recipe -> weight set -> install.

    .venv/bin/python scripts/train_model.py [--install] [--out artifacts/nav_model]
        [--resume] [--preset shipped|scratch|short] [any other `a3d model train` option]

    # the shipped weights (v3): one DAgger round that fine-tunes model v2, the weight set
    # kept in train/nav/weights/v2 (the default preset's parent), ~15 min
    .venv/bin/python scripts/train_model.py --install

1. Runs ``a3d model train`` (a recipe of :mod:`train.nav.recipe`: DAgger rounds that
   fly the previous round's weights and train on where they went, after a round 0
   trained here, the recipe's named parent (model v2) or given with ``--from-weights``)
   at a lowered CPU priority, since the machine may be shared. It checkpoints after
   every epoch; after an interruption the same command with ``--resume`` goes on.
2. Writes curves and the weight set to ``--out``.
3. With ``--install``, copies the weight set into ``a3d/nav/weights/`` (what the package
   ships) and the training curve to ``docs/model_training_curve.png``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

from a3d.cli import main as a3d_main
from a3d.cli.model import DEFAULT_TRAIN_DIR
from a3d.nav.artifacts import MANIFEST_NAME, load_weight_set
from train.nav.curves import CURVE_PNG

REPO = Path(__file__).resolve().parent.parent
PACKAGE_WEIGHTS = REPO / "a3d" / "nav" / "weights"
DOCS_CURVE = REPO / "docs" / "model_training_curve.png"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=DEFAULT_TRAIN_DIR)
    ap.add_argument("--install", action="store_true", help="copy into the package and docs")
    ap.add_argument(
        "--install-only", action="store_true", help="install the weight set in --out as it is"
    )
    ap.add_argument("--nice", type=int, default=10, help="CPU niceness increment (default 10)")
    args, train_args = ap.parse_known_args(argv)
    if args.nice:
        os.nice(args.nice)
    if not args.install_only:
        rc = a3d_main(["model", "train", "--out", str(args.out), *train_args])
        if rc != 0:
            return rc
    if args.install or args.install_only:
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
