"""What ``a3d model ...`` does with its settings: describe and export weight sets, render
datasets, train, evaluate, and compare a flight's decisions with the labels. Each
function takes the command's settings (:mod:`train.nav.settings`) and prints its
result; heavy imports (torch, the renderer) happen inside."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from train.nav.settings import (
    DatasetSettings,
    EvalSettings,
    ExportSettings,
    FlightCheckSettings,
    InfoSettings,
    describe_labels,
    label_config,
    labels_given,
)
from train.nav.splits import (
    eval_frames,
    route_sets,
    sample_config,
    split_shards,
    warn_if_trained_to_other_labels,
)
from train.nav.train_settings import NavTrainSettings


def info(s: InfoSettings) -> None:
    from a3d.nav.artifacts import load_weight_set

    ws = load_weight_set(s.weights)
    checked = ws.verify()  # every file against its manifest entry: a ConfigError, exit 2
    m = ws.manifest
    if s.json:
        print(
            json.dumps(
                {
                    "weights": str(ws.root),
                    "trained": ws.trained,
                    "model": m.get("model"),
                    "parameters": m.get("parameters"),
                    "macs": m.get("macs", {}),
                    "info": m.get("info", {}),
                    "files": {name: m["files"][name] for name in checked},
                    "verified": True,
                },
                indent=2,
            )
        )
        return
    print(f"weight set: {ws.describe()}")
    print(f"model: {m.get('model')}; {m.get('parameters')} parameters")
    for r, macs in m.get("macs", {}).items():
        print(f"  {r} px: {int(macs) / 1e6:.1f} M multiply-adds")
    info = m.get("info", {})
    if "train_minutes" in info:
        print(f"trained {info['train_minutes']} min on {info['train_frames']} frames")
    for name in checked:
        f = m["files"][name]
        print(f"  {name}: {f['bytes']} bytes, sha256 {f['sha256'][:16]}... verified")


def dataset(s: DatasetSettings) -> None:
    from train.nav.recipe import TRAIN_SAMPLE
    from train.nav.shards import write_dataset

    t0 = time.monotonic()
    train, val = route_sets(s.train_routes, s.curvy_routes, s.val_routes, s.seed)
    splits = [
        ("train", train, s.train_frames, s.seed, TRAIN_SAMPLE),
        ("val", val, s.val_frames, s.seed + 1, sample_config()),
    ]
    for split, routes, frames, seed, config in splits:
        paths = write_dataset(s.out / split, routes, frames, seed, config=config)
        print(
            f"{s.out / split}: {frames} frames from {len(routes)} routes in {len(paths)} "
            f"shards ({time.monotonic() - t0:.0f} s)"
        )


def export(s: ExportSettings) -> None:
    from a3d.nav.artifacts import load_model, load_weight_set
    from train.nav.checkpoint import load_road_pose_head, save_road_pose_head
    from train.nav.export import export_weight_set

    ws = load_weight_set(s.weights)
    export_weight_set(
        load_model(s.weights), s.out, trained=ws.trained, info=ws.manifest.get("info")
    )
    head = load_road_pose_head(Path(str(ws.root)))
    save_road_pose_head(head, s.out)  # training only: a fine-tune goes on with it
    print(f"exported {ws.describe()} to {s.out}" + (" (and its road-pose head)" if head else ""))


def evaluate(s: EvalSettings) -> None:
    from a3d.errors import ConfigError
    from a3d.nav.engines import load_engine
    from train.nav.data import load_shards
    from train.nav.pipeline import evaluate_grid, format_angle_table, format_table

    if s.frames < 2:
        raise ConfigError(f"--frames must be at least 2, got {s.frames}")
    if s.data and labels_given(s):
        raise ConfigError(
            "--data holds its labels; --label-near-m/--label-far-m label rendered frames"
        )
    t0 = time.monotonic()
    labels = label_config(s)
    if s.data:
        data = load_shards(list(s.data))
        source = ", ".join(str(p) for p in s.data)
    else:
        warn_if_trained_to_other_labels(s.weights, labels)
        data, source = eval_frames(
            s.routes, s.frames, quiet=s.quiet, other_looks=s.other_looks or 0, labels=labels
        )
        source += f", labels {describe_labels(labels)}"
    with load_engine(s.engine, threads=s.threads, weights_dir=s.weights) as engine:
        rows = evaluate_grid(engine, data, quiet=s.quiet)
        desc = engine.describe()
    if s.json:
        json.dump([m.as_json() for m in rows], sys.stdout, indent=2)
        print()
        return
    print(f"{desc}\non {source}, in {time.monotonic() - t0:.0f} s\n")
    print(format_table(rows))
    print()
    print(format_angle_table(rows))


def flight_check(s: FlightCheckSettings) -> None:
    import numpy as np

    from train.nav.flight_labels import decisions_vs_labels
    from train.nav.metrics import rmse_by_angle

    labels = label_config(s)
    d = decisions_vs_labels(s.log, s.route, labels)
    bins = rmse_by_angle(d.prediction_rad, d.label_rad)
    print(
        f"{s.log}: {len(d)} decisions on {d.route.name}, s = {d.s_m[0]:.0f}-{d.s_m[-1]:.0f} m; "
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
    if s.each_decision:
        print("\n    s_m  lateral_m   label    pred")
        rows = zip(d.s_m, d.lateral_offset_m, d.label_rad, d.prediction_rad, strict=True)
        for s_m, lat, lab_v, pred in rows:
            print(f"{s_m:7.1f}  {lat:+9.2f}  {lab_v:+6.2f}  {pred:+6.2f}")


def train(s: NavTrainSettings) -> None:
    """The recipe on frames rendered as training goes, or round 0's configuration on
    the shards of ``--data``."""
    from train.nav.pipeline import train_and_export

    s.check()  # before the validation frames render
    if s.data is None:
        train_rendered(s)
        return
    resume = None
    extra: dict[str, Any] = {}
    if s.resume:
        from train.nav.checkpoint import load_checkpoint

        resume, extra = load_checkpoint(s.out)
    train_and_export(
        s.train_config(),
        split_shards(s.data, "train"),
        split_shards(s.data, "val"),
        s.out,
        resume=resume,
        checkpoint_extra=extra,
        quiet=s.quiet,
    )


def train_rendered(s: NavTrainSettings) -> dict[str, Any]:
    """The recipe on frames rendered as training goes; validation frames rendered once."""
    from train.nav.dataset import sample_frames
    from train.nav.recipe import frames_to_dataset, run_recipe

    seed = s.training_seed
    train, val = route_sets(s.train_routes, s.curvy_routes, s.val_routes, seed)
    recipe = s.recipe()
    t0 = time.monotonic()
    val_data = frames_to_dataset(
        list(sample_frames(val, s.val_frames, seed + 1, sample_config(), labels=recipe.labels)),
        "rendered validation frames",
    )
    print(f"{len(val_data)} validation frames rendered in {time.monotonic() - t0:.0f} s")
    return run_recipe(
        recipe,
        s.out,
        train,
        val_data,
        seed=seed,
        threads=s.threads,
        resume=s.resume,
        quiet=s.quiet,
        from_weights=s.from_weights,
    )
