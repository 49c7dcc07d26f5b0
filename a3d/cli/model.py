"""``a3d model ...``: dataset, export and evaluation of the navigation model (training:
:mod:`a3d.cli.model_train`).

It lives in ``hil`` because making data and evaluating need the simulated world
(``sim.world``); the model itself and its engines are in ``a3d.nav``. Heavy imports
(torch, the renderer) happen inside the handlers so that ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from a3d.errors import ConfigError
from a3d.options.types import (
    COUNT,
    COUNT_OR_ZERO,
    SEED,
    Number,
    add_aliased,
    count,
    input_dir,
    input_file,
    name_or_text_file,
    output_path,
)

if TYPE_CHECKING:
    from sim.world.labels import LabelConfig

DEFAULT_DATASET_DIR = Path("artifacts/nav_dataset")
DEFAULT_TRAIN_DIR = Path("artifacts/nav_model")
# Training routes: generated roads and curvy paths (training seeds). Validation uses
# training-range seeds never trained on; evaluation the shipped routes (never trained
# on) plus generated routes with seeds outside the training range.
DEFAULT_TRAIN_ROUTES = 40
DEFAULT_CURVY_ROUTES = 40
DEFAULT_VAL_ROUTES = 2  # of each family
DEFAULT_VAL_FRAMES = 600
DEFAULT_EVAL_ROUTES: tuple[str, ...] = ("campus", "coastline")
DEFAULT_EVAL_GENERATED = 2  # plus this many routes of each family from held-out seeds
DEFAULT_EVAL_FRAMES = 1000
EVAL_SEED = 1_000_003
VAL_SEED_OFFSET = 500_000
WEIGHTS = input_dir("weight set")
ROUTE_FILE = name_or_text_file("route file")


def register(sub: argparse._SubParsersAction[Any]) -> None:
    from a3d.crops import CROPS
    from a3d.engine_kinds import ENGINE_KINDS

    p = sub.add_parser(
        "model",
        help="the navigation model: make data, train, export, evaluate",
        description="The DroNet + SPP navigation model (a3d.nav): data, training, evaluation.",
    )
    msub = p.add_subparsers(dest="model_command", metavar="MODEL_COMMAND", required=True)

    info = msub.add_parser(
        "info",
        help="describe a weight set and verify its files (default: the shipped one)",
        description="Describe a weight set and check every file against its manifest "
        "(SHA-256, size): exit 2 when one is missing, truncated or edited.",
    )
    info.add_argument("--weights", type=WEIGHTS, help="weight-set folder (default: shipped)")
    info.add_argument("--json", action="store_true", help="print the description as JSON")
    info.set_defaults(func=_info)

    imp = msub.add_parser(
        "import-dronet",
        help="the original DroNet's Keras weights (.h5) as a weight set (default: the "
        "published ones, shipped)",
        description="Port DroNet's Keras 2 HDF5 weights (Loquercio et al. 2018; the "
        "published real-world ones ship with a3d, MIT licence) into a weight set the stack "
        "serves: state dict, TorchScript and ONNX at 200 px, DroNet's crop, a manifest "
        "with their hashes. The steering is negated to the project's right-positive "
        "convention (DroNet's positive is a turn to the left).",
    )
    imp.add_argument(
        "h5",
        nargs="?",
        type=input_file("DroNet weights"),
        default=None,
        metavar="H5",
        help="Keras weights of DroNet's resnet8 (default: the published ones, shipped)",
    )
    imp.add_argument(
        "--out",
        type=output_path("weight-set folder", folder=True),
        required=True,
        help="destination folder",
    )
    imp.add_argument(
        "--steering-scale",
        type=Number(lo=0.01, hi=10.0),
        default=1.0,
        help="steering in rad = -SCALE x DroNet's output (its unit is the Udacity car's "
        "steering-wheel angle in rad; its authors fly it as a yaw command clipped to "
        "[-1, 1]) (default: 1)",
    )
    imp.set_defaults(func=_import_dronet)

    ds = msub.add_parser(
        "dataset",
        help="training/validation shards: rendered from generated routes, or from flight logs",
        description="Render .npz shards (448 px grayscale frames + labels) from seeded "
        "generated routes. Validation uses other seeds; the shipped routes stay held out. "
        "With --from-log, label the frames of flight logs instead.",
    )
    ds.add_argument(
        "--out",
        type=output_path("dataset folder", folder=True),
        default=DEFAULT_DATASET_DIR,
        help="output folder",
    )
    add_route_args(ds)
    ds.add_argument("--train-frames", type=COUNT, default=8000, help="training frames to render")
    ds.add_argument(
        "--val-frames", type=COUNT, default=DEFAULT_VAL_FRAMES, help="validation frames to render"
    )
    from a3d.cli.model_dataset import add_format_args, add_log_args

    add_format_args(ds)
    add_log_args(ds)
    ds.set_defaults(func=_dataset)

    from a3d.cli.model_train import register_train

    register_train(msub)

    ex = msub.add_parser(
        "export",
        help="re-export TorchScript/ONNX from a weight set's state dict",
        description="Re-export a weight set (e.g. after a runtime upgrade) from its state dict.",
    )
    ex.add_argument("--weights", type=WEIGHTS, help="source weight set (default: shipped)")
    ex.add_argument(
        "--out",
        type=output_path("weight-set folder", folder=True),
        required=True,
        help="destination folder",
    )
    ex.set_defaults(func=_export)

    ev = msub.add_parser(
        "eval",
        help="accuracy for every resolution x JPEG quality on held-out routes",
        description="Steering RMSE/EVA and collision accuracy/F1 for the weight set's "
        "resolutions (112/224/448 px; 200 for the original DroNet) x {raw, JPEG 95, 60, "
        "10}. Frames are rendered on the fly from held-out routes "
        "(or read from --data shards); nothing is downloaded.",
    )
    ev.add_argument(
        "--route",
        action="append",
        type=ROUTE_FILE,
        help="route name or file to evaluate on; repeatable (default: campus, coastline "
        "and two generated routes from held-out seeds)",
    )
    ev.add_argument(
        "--data",
        type=input_file("shard"),
        nargs="+",
        action="extend",
        metavar="SHARD",
        help="evaluate on these .npz shards instead (repeatable)",
    )
    ev.add_argument(
        "--other-looks",
        type=COUNT,
        metavar="N",
        help="evaluate on N held-out generated routes with random looks instead "
        "(sim.world.generator.other_look_routes)",
    )
    ev.add_argument(
        "--frames",
        type=count(2),
        default=DEFAULT_EVAL_FRAMES,
        help="frames in all (spread by length)",
    )
    add_label_args(
        ev,
        "score against the label a model was trained to (its manifest's "
        "info.recipe.labels; the targets are stated for the default)",
    )
    ev.add_argument(
        "--crop",
        choices=CROPS,
        default=None,
        help="how a frame is cut before the model: DroNet's (resized to 320 x 240, the "
        "bottom-centre 200 x 200) or the project's centre square (default: the weight set's)",
    )
    ev.add_argument("--engine", default="onnx", choices=ENGINE_KINDS, help="inference engine")
    ev.add_argument("--threads", type=COUNT, default=1, help="inference threads")
    ev.add_argument("--weights", type=WEIGHTS, help="weight-set folder (default: shipped)")
    ev.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_eval)

    fc = msub.add_parser(
        "flight-check",
        help="compare a flight's decisions with the geometric labels along it",
        description="For every /nav/decision of a HIL flight log, the steering label "
        "(sim.world.labels) at the true pose (/sim/vehicle_pose) when its frame was "
        "captured: RMSE by |label| and the mean prediction/label ratio (below 1: the "
        "model under-steers), and with --trace the whole flight decision by decision.",
    )
    fc.add_argument("log", type=input_file("flight log"), help="flight log (.mcap) of a3d hil run")
    fc.add_argument(
        "--route", type=ROUTE_FILE, help="route name or file (default: the one in the log)"
    )
    add_aliased(
        fc, "--each-decision", ("--trace",), action="store_true", help="print every decision"
    )
    add_label_args(fc, "the label the decisions are compared with")
    fc.set_defaults(func=_flight_check)


def add_route_args(p: argparse.ArgumentParser, *, recipe_seed: bool = False) -> None:
    p.add_argument(
        "--train-routes", type=COUNT_OR_ZERO, default=DEFAULT_TRAIN_ROUTES, help="generated roads"
    )
    p.add_argument(
        "--curvy-routes",
        type=COUNT_OR_ZERO,
        default=DEFAULT_CURVY_ROUTES,
        help="generated curvy paths (tight, sharp bends)",
    )
    p.add_argument(
        "--val-routes",
        type=COUNT,
        default=DEFAULT_VAL_ROUTES,
        help="validation routes of each family",
    )
    if recipe_seed:
        p.add_argument(
            "--seed", type=SEED, default=None, help="first route seed; training seed "
            "(default: the recipe's)",
        )  # fmt: skip
    else:
        p.add_argument("--seed", type=SEED, default=0, help="first route seed; training seed")


LABEL_OPTIONS_NOTE = (
    "nearer points centre harder and weave at long latencies "
    "(experiments/2026-12-24-imperfect-perceiver.md)"
)


def add_label_args(p: argparse.ArgumentParser, note: str) -> None:
    """``--label-near-m``/``--label-far-m``: the steering label's two look-ahead points
    (sim.world.labels.LabelConfig), the same flags for training and for scoring."""
    p.add_argument(
        "--label-near-m",
        type=Number(lo=0.5, hi=100.0),
        default=None,
        help=f"the steering label's near look-ahead point in m; {note} (default: 8)",
    )
    p.add_argument(
        "--label-far-m",
        type=Number(lo=0.5, hi=100.0),
        default=None,
        help="the steering label's far look-ahead point in m (default: 16)",
    )


def label_config(ns: argparse.Namespace, base: LabelConfig | None = None) -> LabelConfig:
    """The LabelConfig of ``--label-near-m``/``--label-far-m`` over ``base`` (default:
    the default labels); ``base`` itself when neither flag is given."""
    from dataclasses import replace

    from sim.world.labels import LabelConfig

    base = base or LabelConfig()
    near, far = getattr(ns, "label_near_m", None), getattr(ns, "label_far_m", None)
    if near is None and far is None:
        return base
    return replace(
        base,
        lookahead_m=base.lookahead_m if near is None else near,
        far_lookahead_m=base.far_lookahead_m if far is None else far,
    )


def labels_given(ns: argparse.Namespace) -> bool:
    return getattr(ns, "label_near_m", None) is not None or (
        getattr(ns, "label_far_m", None) is not None
    )


def _flight_check(ns: argparse.Namespace) -> int:
    import math

    import numpy as np

    from train.nav.flight_labels import decisions_vs_labels
    from train.nav.metrics import rmse_by_angle

    labels = label_config(ns)
    d = decisions_vs_labels(ns.log, ns.route, labels)
    bins = rmse_by_angle(d.prediction_rad, d.label_rad)
    print(
        f"{ns.log}: {len(d)} decisions on {d.route.name}, s = {d.s_m[0]:.0f}-{d.s_m[-1]:.0f} m; "
        f"steering RMSE against the geometric label ({describe_labels(labels)}) at the "
        "capture pose "
        f"{math.sqrt(float(np.mean(d.error_rad**2))):.3f} rad\n"
    )
    print("| abs(label) rad | decisions | RMSE rad | mean prediction / label |")
    print("|---|---|---|---|")
    for name, (err, ratio, n) in bins.items():
        if n:
            r = "-" if math.isnan(ratio) else f"{ratio:.2f}"
            print(f"| {name} | {n} | {err:.3f} | {r} |")
    if ns.each_decision:
        print("\n    s_m  lateral_m   label    pred")
        rows = zip(d.s_m, d.lateral_offset_m, d.label_rad, d.prediction_rad, strict=True)
        for s, lat, lab_v, pred in rows:
            print(f"{s:7.1f}  {lat:+9.2f}  {lab_v:+6.2f}  {pred:+6.2f}")
    return 0


def _import_dronet(ns: argparse.Namespace) -> int:
    from a3d.nav.artifacts import load_weight_set
    from train.nav.dronet_import import import_dronet

    out = import_dronet(ns.h5, ns.out, ns.steering_scale)
    ws = load_weight_set(out)
    print(f"wrote {ws.describe()}: {ws.manifest['info']['source']}")
    print(f"  {ws.manifest['info']['steering']}")
    print(f"  {ws.resolution_note()}")
    return 0


def _info(ns: argparse.Namespace) -> int:
    from a3d.nav.artifacts import load_weight_set

    ws = load_weight_set(ns.weights)
    checked = ws.verify()  # every file against its manifest entry: a ConfigError, exit 2
    m = ws.manifest
    info = m.get("info", {})
    if ns.json:
        print(
            json.dumps(
                {
                    "weights": str(ws.root),
                    "trained": ws.trained,
                    "model": m.get("model"),
                    "architecture": ws.architecture,
                    "resolutions_px": list(ws.resolutions_px),
                    "crop": ws.crop,
                    "parameters": m.get("parameters"),
                    "macs": m.get("macs", {}),
                    "info": m.get("info", {}),
                    "files": {name: m["files"][name] for name in checked},
                    "verified": True,
                },
                indent=2,
            )
        )
        return 0
    print(f"weight set: {ws.describe()}")
    print(f"model: {m.get('model')}; {m.get('parameters')} parameters")
    print(f"input: {', '.join(map(str, ws.resolutions_px))} px, {ws.crop} crop")
    for r, macs in m.get("macs", {}).items():
        print(f"  {r} px: {int(macs) / 1e6:.1f} M multiply-adds")
    for key in ("source", "trained_on", "steering", "preprocessing"):
        if key in info:
            print(f"{key.replace('_', ' ')}: {info[key]}")
    note = ws.resolution_note()
    if note:
        print(note)
    if "train_minutes" in info:
        print(f"trained {info['train_minutes']} min on {info['train_frames']} frames")
    for name in checked:
        f = m["files"][name]
        print(f"  {name}: {f['bytes']} bytes, sha256 {f['sha256'][:16]}... verified")
    return 0


def sample_config() -> Any:
    """How the model's validation and evaluation frames are placed (the world's
    :class:`~train.nav.dataset.SampleConfig` defaults: a third before obstacles, a
    quarter on lagging flights, a fifth in bends, nose-down cruise trim; the routes' own
    looks). Training frames add random looks (``train.nav.recipe.TRAIN_SAMPLE``)."""
    from train.nav.dataset import SampleConfig

    return SampleConfig()


def route_sets(n_road: int, n_curvy: int, n_val: int, seed: int) -> tuple[list[Any], list[Any]]:
    """(training routes, validation routes): generated roads and curvy paths."""
    from sim.world.generator import curvy_training_routes, training_routes

    train = training_routes(n_road, seed) + curvy_training_routes(n_curvy, seed)
    vseed = seed + VAL_SEED_OFFSET
    val = training_routes(n_val, vseed) + curvy_training_routes(n_val, vseed)
    if not train:
        raise ConfigError("no training routes: give --train-routes or --curvy-routes > 0")
    return train, val


def _dataset(ns: argparse.Namespace) -> int:
    from a3d.cli.model_dataset import run_dataset

    return run_dataset(ns, lambda out: _render_dataset(ns, out))


def _render_dataset(ns: argparse.Namespace, out: Path) -> None:
    from train.nav.recipe import TRAIN_SAMPLE
    from train.nav.shards import write_dataset

    t0 = time.monotonic()
    train, val = route_sets(ns.train_routes, ns.curvy_routes, ns.val_routes, ns.seed)
    splits = [
        ("train", train, ns.train_frames, ns.seed, TRAIN_SAMPLE),
        ("val", val, ns.val_frames, ns.seed + 1, sample_config()),
    ]
    for split, routes, frames, seed, config in splits:
        paths = write_dataset(out / split, routes, frames, seed, config=config)
        print(
            f"{out / split}: {frames} frames from {len(routes)} routes in {len(paths)} shards "
            f"({time.monotonic() - t0:.0f} s)"
        )


def split_shards(folder: Path, split: str) -> list[Path]:
    paths = sorted((folder / split).glob("*.npz"))
    if split == "train" and not paths:
        raise ConfigError(
            f"no training shards in {folder / split}; "
            f"make them with `a3d model dataset --out {folder}`"
        )
    return paths


def eval_routes(routes: list[str] | None, other_looks: int = 0) -> list[Any]:
    from sim.world.generator import curvy_evaluation_routes, evaluation_routes, other_look_routes
    from sim.world.route_io import load_route

    if other_looks:
        return other_look_routes(other_looks)
    if routes:
        return [load_route(r) for r in routes]
    return (
        [load_route(r) for r in DEFAULT_EVAL_ROUTES]
        + evaluation_routes(DEFAULT_EVAL_GENERATED)
        + curvy_evaluation_routes(DEFAULT_EVAL_GENERATED)
    )


def eval_frames(
    routes: list[str] | None,
    frames: int,
    seed: int = EVAL_SEED,
    quiet: bool = True,
    other_looks: int = 0,
    labels: LabelConfig | None = None,
) -> tuple[Any, str]:
    """Held-out frames rendered on the fly (as a NavDataset) and a description of them;
    ``labels`` (a LabelConfig) defaults to the default labels."""
    from a3d.progress import progress_bar
    from train.nav.dataset import sample_frames
    from train.nav.recipe import frames_to_dataset

    chosen = eval_routes(routes, other_looks)
    fr = []
    with progress_bar(frames, "render", unit="frame", quiet=quiet) as bar:
        for f in sample_frames(chosen, frames, seed, sample_config(), labels=labels):
            fr.append(f)
            bar.update(1)
    data = frames_to_dataset(fr, "rendered evaluation frames")
    names = ", ".join(r.name for r in chosen)
    return data, f"{frames} frames rendered from {names} (seed {seed})"


def _export(ns: argparse.Namespace) -> int:
    from a3d.nav.artifacts import load_model, load_weight_set
    from train.nav.checkpoint import load_road_pose_head, save_road_pose_head
    from train.nav.export import export_weight_set

    ws = load_weight_set(ns.weights)
    export_weight_set(
        load_model(ns.weights),
        ns.out,
        trained=ws.trained,
        info=ws.manifest.get("info"),
        resolutions_px=ws.resolutions_px,
        crop=ws.crop,
    )
    head = load_road_pose_head(Path(ns.weights))
    save_road_pose_head(head, Path(ns.out))  # training only: a fine-tune goes on with it
    print(f"exported {ws.describe()} to {ns.out}" + (" (and its road-pose head)" if head else ""))
    return 0


def describe_labels(labels: LabelConfig) -> str:
    return f"near {labels.lookahead_m:g} m, far {labels.far_lookahead_m:g} m"


def _warn_if_trained_to_other_labels(weights: Path | None, labels: LabelConfig) -> None:
    """A model trained to other look-ahead points scores worse against these for reasons
    that are not its error: say so, with the flags that score it against its own."""
    from a3d.nav.artifacts import load_weight_set

    trained = load_weight_set(weights).manifest.get("info", {}).get("recipe", {}).get("labels")
    if not isinstance(trained, dict):
        return  # trained before the labels were recorded: to the default ones
    near, far = trained.get("lookahead_m"), trained.get("far_lookahead_m")
    if not (isinstance(near, (int, float)) and isinstance(far, (int, float))):
        return
    if (near, far) != (labels.lookahead_m, labels.far_lookahead_m):
        print(
            f"note: these weights were trained to labels near {near:g} m, far {far:g} m, "
            f"scored here against {describe_labels(labels)}; --label-near-m {near:g} "
            f"--label-far-m {far:g} scores them against their own",
            file=sys.stderr,
        )


def _eval(ns: argparse.Namespace) -> int:
    from a3d.nav.engines import load_engine
    from train.nav.data import load_shards
    from train.nav.pipeline import evaluate_grid, format_angle_table, format_table

    if ns.frames < 2:
        raise ConfigError(f"--frames must be at least 2, got {ns.frames}")
    if ns.data and labels_given(ns):
        raise ConfigError(
            "--data holds its labels; --label-near-m/--label-far-m label rendered frames"
        )
    t0 = time.monotonic()
    labels = label_config(ns)
    if ns.data:
        data = load_shards(ns.data)
        source = ", ".join(str(p) for p in ns.data)
    else:
        _warn_if_trained_to_other_labels(ns.weights, labels)
        data, source = eval_frames(
            ns.route, ns.frames, quiet=ns.quiet, other_looks=ns.other_looks or 0, labels=labels
        )
        source += f", labels {describe_labels(labels)}"
    with load_engine(ns.engine, threads=ns.threads, weights_dir=ns.weights) as engine:
        crop = ns.crop or engine.crop
        rows = evaluate_grid(engine, data, quiet=ns.quiet, crop=crop)
        desc = engine.describe()
    if ns.json:
        json.dump([{**m.as_json(), "crop": crop} for m in rows], sys.stdout, indent=2)
        print()
        return 0
    print(f"{desc}\non {source}, {crop} crop, in {time.monotonic() - t0:.0f} s\n")
    print(format_table(rows))
    print()
    print(format_angle_table(rows))
    return 0


def main_dataset(argv: list[str]) -> int:
    """``a3d model dataset ARGV`` from Python (used by scripts/train_model.py)."""
    from a3d.cli import main

    return main(["model", "dataset", *argv])
