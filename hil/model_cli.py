"""``a3d model ...``: dataset, training, export and evaluation of the navigation model.

It lives in ``hil`` because making data and evaluating need the simulated world
(``hil.world``); the model itself and its engines are in ``a3d.nav``. Heavy imports
(torch, the renderer) happen inside the handlers so that ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError

DEFAULT_DATASET_DIR = Path("artifacts/nav_dataset")
DEFAULT_TRAIN_DIR = Path("artifacts/nav_model")
# Held out from training: the shipped routes (never trained on) plus generated routes
# with seeds outside the training range.
DEFAULT_EVAL_ROUTES: tuple[str, ...] = ("campus", "coastline")
DEFAULT_EVAL_GENERATED = 2  # plus this many routes from the world's held-out seeds
DEFAULT_EVAL_FRAMES = 600
EVAL_SEED = 1_000_003
VAL_SEED_OFFSET = 500_000


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "model",
        help="the navigation model: make data, train, export, evaluate",
        description="The DroNet + SPP navigation model (a3d.nav): data, training, evaluation.",
    )
    msub = p.add_subparsers(dest="model_command", metavar="MODEL_COMMAND", required=True)

    info = msub.add_parser("info", help="describe a weight set (default: the shipped one)")
    info.add_argument("--weights", type=Path, help="weight-set folder (default: shipped)")
    info.set_defaults(func=_info)

    ds = msub.add_parser(
        "dataset",
        help="render training/validation shards from generated routes",
        description="Render .npz shards (448 px grayscale frames + labels) from seeded "
        "generated routes. Validation uses other seeds; the shipped routes stay held out.",
    )
    ds.add_argument("--out", type=Path, default=DEFAULT_DATASET_DIR, help="output folder")
    ds.add_argument("--train-routes", type=int, default=20, help="generated training routes")
    ds.add_argument("--train-frames", type=int, default=8000)
    ds.add_argument("--val-routes", type=int, default=2, help="generated validation routes")
    ds.add_argument("--val-frames", type=int, default=800)
    ds.add_argument("--seed", type=int, default=0, help="first training route seed")
    ds.set_defaults(func=_dataset)

    tr = msub.add_parser(
        "train",
        help="train from shards, write curves and a weight set",
        description="Train DroNet+SPP with DroNet's hard-mined loss and beta schedule, "
        "random resolution per batch and JPEG augmentation; export the weight set.",
    )
    tr.add_argument("--data", type=Path, default=DEFAULT_DATASET_DIR, help="dataset folder")
    tr.add_argument("--out", type=Path, default=DEFAULT_TRAIN_DIR, help="output folder")
    tr.add_argument("--epochs", type=int, default=None)
    tr.add_argument("--steps-per-epoch", type=int, default=None)
    tr.add_argument("--batch-size", type=int, default=None)
    tr.add_argument("--threads", type=int, default=2)
    tr.add_argument("--seed", type=int, default=0)
    tr.set_defaults(func=_train)

    ex = msub.add_parser(
        "export",
        help="re-export TorchScript/ONNX from a weight set's state dict",
        description="Re-export a weight set (e.g. after a runtime upgrade) from its state dict.",
    )
    ex.add_argument("--weights", type=Path, help="source weight set (default: shipped)")
    ex.add_argument("--out", type=Path, required=True, help="destination folder")
    ex.set_defaults(func=_export)

    ev = msub.add_parser(
        "eval",
        help="accuracy for every resolution x JPEG quality on held-out routes",
        description="Steering RMSE/EVA and collision accuracy/F1 for 112/224/448 px x "
        "{raw, JPEG 95, 60, 10}. Frames are rendered on the fly from held-out routes "
        "(or read from --data shards); nothing is downloaded.",
    )
    ev.add_argument(
        "--route",
        action="append",
        help="route name or file to evaluate on (repeatable; default: campus, coastline "
        "and two generated routes from held-out seeds)",
    )
    ev.add_argument("--data", type=Path, nargs="+", help="evaluate on these .npz shards instead")
    ev.add_argument(
        "--frames", type=int, default=DEFAULT_EVAL_FRAMES, help="frames in all (spread by length)"
    )
    ev.add_argument("--engine", default="onnx", choices=("onnx", "torchscript", "fastest"))
    ev.add_argument("--threads", type=int, default=1)
    ev.add_argument("--weights", type=Path, help="weight-set folder (default: shipped)")
    ev.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    ev.set_defaults(func=_eval)


def _info(ns: argparse.Namespace) -> int:
    from a3d.nav.artifacts import load_weight_set

    ws = load_weight_set(ns.weights)
    m = ws.manifest
    print(f"weight set: {ws.describe()}")
    print(f"model: {m.get('model')}; {m.get('parameters')} parameters")
    for r, macs in m.get("macs", {}).items():
        print(f"  {r} px: {int(macs) / 1e6:.1f} M multiply-adds")
    info = m.get("info", {})
    if "train_minutes" in info:
        print(f"trained {info['train_minutes']} min on {info['train_frames']} frames")
    for name, f in m["files"].items():
        print(f"  {name}: {f['bytes']} bytes, sha256 {f['sha256'][:16]}...")
    return 0


def sample_config() -> Any:
    """The world's frame sampling, with more frames placed before obstacles than its
    default so that about one training frame in six is a collision."""
    from hil.world.dataset import SampleConfig

    return SampleConfig(near_obstacle_frac=0.45)


def _dataset(ns: argparse.Namespace) -> int:
    from hil.world.dataset import write_dataset
    from hil.world.generator import training_routes

    out: Path = ns.out
    t0 = time.monotonic()
    # Validation routes are generated training-range seeds never used for training;
    # evaluation (a model eval) uses the world's held-out seeds and the shipped routes.
    splits = [
        ("train", training_routes(ns.train_routes, ns.seed), ns.train_frames, ns.seed),
        (
            "val",
            training_routes(ns.val_routes, ns.seed + VAL_SEED_OFFSET),
            ns.val_frames,
            ns.seed + 1,
        ),
    ]
    for split, routes, frames, seed in splits:
        paths = write_dataset(out / split, routes, frames, seed, config=sample_config())
        print(
            f"{out / split}: {frames} frames from {len(routes)} routes in {len(paths)} shards "
            f"({time.monotonic() - t0:.0f} s)"
        )
    return 0


def _shards(folder: Path, split: str) -> list[Path]:
    paths = sorted((folder / split).glob("*.npz"))
    if split == "train" and not paths:
        raise ConfigError(
            f"no training shards in {folder / split}; "
            f"make them with `a3d model dataset --out {folder}`"
        )
    return paths


def eval_frames(routes: list[str] | None, frames: int, seed: int = EVAL_SEED) -> tuple[Any, str]:
    """Held-out frames rendered on the fly (as a NavDataset) and a description of them."""
    import numpy as np

    from a3d.nav.data import check_arrays
    from hil.world.dataset import sample_frames
    from hil.world.generator import evaluation_routes
    from hil.world.route_io import load_route

    chosen: list[Any] = (
        [load_route(r) for r in routes]
        if routes
        else [load_route(r) for r in DEFAULT_EVAL_ROUTES]
        + evaluation_routes(DEFAULT_EVAL_GENERATED)
    )
    fr = list(sample_frames(chosen, frames, seed, sample_config()))
    data = check_arrays(
        np.stack([f.image for f in fr]),
        np.array([f.labels.steering_rad for f in fr], np.float32),
        np.array([f.labels.collision for f in fr], np.uint8),
        "rendered evaluation frames",
    )
    names = ", ".join(r.name for r in chosen)
    return data, f"{frames} frames rendered from {names} (seed {seed})"


def _train(ns: argparse.Namespace) -> int:
    from dataclasses import replace

    from a3d.nav.pipeline import train_and_export
    from a3d.nav.training import TrainConfig

    cfg = TrainConfig(threads=ns.threads, seed=ns.seed)
    for field in ("epochs", "steps_per_epoch", "batch_size"):
        value = getattr(ns, field)
        if value is not None:
            cfg = replace(cfg, **{field: value})
    train_and_export(cfg, _shards(ns.data, "train"), _shards(ns.data, "val"), ns.out)
    return 0


def _export(ns: argparse.Namespace) -> int:
    from a3d.nav.artifacts import load_model, load_weight_set
    from a3d.nav.export import export_weight_set

    ws = load_weight_set(ns.weights)
    export_weight_set(
        load_model(ns.weights), ns.out, trained=ws.trained, info=ws.manifest.get("info")
    )
    print(f"exported {ws.describe()} to {ns.out}")
    return 0


def _eval(ns: argparse.Namespace) -> int:
    from a3d.nav.data import load_shards
    from a3d.nav.engines import load_engine
    from a3d.nav.pipeline import evaluate_grid, format_table

    if ns.frames < 2:
        raise ConfigError(f"--frames must be at least 2, got {ns.frames}")
    t0 = time.monotonic()
    if ns.data:
        data = load_shards(ns.data)
        source = ", ".join(str(p) for p in ns.data)
    else:
        data, source = eval_frames(ns.route, ns.frames)
    with load_engine(ns.engine, threads=ns.threads, weights_dir=ns.weights) as engine:
        rows = evaluate_grid(engine, data)
        desc = engine.describe()
    if ns.json:
        json.dump([m.as_json() for m in rows], sys.stdout, indent=2)
        print()
        return 0
    print(f"{desc}\non {source}, in {time.monotonic() - t0:.0f} s\n")
    print(format_table(rows))
    return 0


def main_dataset(argv: list[str]) -> int:
    """``a3d model dataset ARGV`` from Python (used by scripts/train_model.py)."""
    from a3d.cli import main

    return main(["model", "dataset", *argv])
