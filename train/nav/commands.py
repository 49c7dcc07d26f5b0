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
    ImportDronetSettings,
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
        return
    print(f"weight set: {ws.describe()}")
    print(f"model: {m.get('model')}; {m.get('parameters')} parameters")
    print(f"input: {', '.join(map(str, ws.resolutions_px))} px, {ws.crop} crop")
    for r, macs in m.get("macs", {}).items():
        print(f"  {r} px: {int(macs) / 1e6:.1f} M multiply-adds")
    info = m.get("info", {})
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


def dataset(s: DatasetSettings) -> None:
    """``a3d model dataset``: frames from flight logs (``--from-log``), from DroNet's
    folders (``--from-dronet``) or rendered from generated routes, into ``--out`` as the
    project's shards or (``--format dronet``) DroNet's folders."""
    from a3d.errors import ConfigError

    if s.from_log and s.from_dronet:
        raise ConfigError("give --from-log or --from-dronet, not both")

    def make(into: Path) -> None:
        if s.from_log:
            dataset_from_logs(s, into)
        elif s.from_dronet:
            from train.nav.dronet_folders import import_dronet

            m = import_dronet(list(s.from_dronet), into)
            print(f"{into}: {m['frames']} frames of {len(m['experiments'])} DroNet experiments")
        else:
            render_dataset(s, into)

    if s.format == "a3d":
        make(s.out)
        return
    import tempfile

    from train.nav.dronet_folders import shards_to_dronet

    s.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=s.out, prefix=".shards-") as tmp:
        make(Path(tmp))
        splits = {d.name: sorted(d.glob("shard-*.npz")) for d in Path(tmp).iterdir() if d.is_dir()}
        key = "experiment" if s.from_dronet else ("log" if s.from_log else "route")
        written = shards_to_dronet(splits, s.out, name_key=key)
    print(f"{s.out}: DroNet folders, {sum(written.values())} frames in {len(written)} experiments")


def render_dataset(s: DatasetSettings, out: Path) -> None:
    """Training and validation shards rendered from the generated routes."""
    from train.nav.recipe import TRAIN_SAMPLE
    from train.nav.shards import write_dataset

    t0 = time.monotonic()
    train, val = route_sets(s.train_routes, s.curvy_routes, s.val_routes, s.seed)
    splits = [
        ("train", train, s.train_frames, s.seed, TRAIN_SAMPLE),
        ("val", val, s.val_frames, s.seed + 1, sample_config()),
    ]
    for split, routes, frames, seed, config in splits:
        paths = write_dataset(out / split, routes, frames, seed, config=config)
        print(
            f"{out / split}: {frames} frames from {len(routes)} routes in {len(paths)} "
            f"shards ({time.monotonic() - t0:.0f} s)"
        )


def dataset_from_logs(s: DatasetSettings, out: Path) -> None:
    """The frames of ``--from-log`` labelled at their poses on the centreline (a route
    file, a drawn road or the flown mean track)."""
    from a3d.errors import ConfigError
    from sim.world.labels import LabelConfig
    from sim.world.route_import import DEFAULT_DRAWN_SIGMA_M, centreline_route
    from train.nav.log_dataset import (
        DEFAULT_ROAD_WIDTH_M,
        DEFAULT_TRACK_SIGMA_M,
        LogDatasetConfig,
        flown_centreline,
        write_log_dataset,
    )
    from train.nav.log_labels import LogLabelConfig

    logs = list(s.from_log)
    if s.log_route and s.centreline_log:
        raise ConfigError("--centreline-log makes the centreline from flights; not with --route")
    label = LogLabelConfig(
        labels=LabelConfig(),
        max_pose_age_s=s.max_pose_age_s,
        max_offset_m=s.max_offset_m,
        min_altitude_m=s.min_altitude_m,
        every_s=s.every_s,
    )
    if s.log_route:
        sigma = DEFAULT_DRAWN_SIGMA_M if s.centreline_sigma_m is None else s.centreline_sigma_m
        centreline = centreline_route(s.log_route, s.road_width_m, sigma)
        if s.road_width_m is not None and centreline.kind == "file":
            raise ConfigError(f"{s.log_route} has its own road width; drop --road-width-m")
    else:
        sigma = DEFAULT_TRACK_SIGMA_M if s.centreline_sigma_m is None else s.centreline_sigma_m
        width = DEFAULT_ROAD_WIDTH_M if s.road_width_m is None else s.road_width_m
        sources = list(s.centreline_log) or logs
        centreline = flown_centreline(sources, s.pose, width, sigma, s.min_altitude_m)
        print(
            f"centreline: the mean track of {len(sources)} flight(s), "
            f"{centreline.route.length_m:.0f} m, smoothed over {sigma:g} m"
        )
    cfg = LogDatasetConfig(label=label, pose=s.pose, collision=s.collision, val_frac=s.val_frac)
    m = write_log_dataset(logs, out, centreline, cfg, s.collision_marks)
    dropped = sum(sum(r["dropped"].values()) for r in m["logs"])
    print(
        f"{out}: {m['train_frames']} training and {m['val_frames']} validation frames "
        f"from {len(logs)} log(s) ({dropped} dropped), collision labels: "
        f"{m['collision_labels']}; {m['seconds']:.0f} s"
    )


def import_dronet(s: ImportDronetSettings) -> None:
    """``a3d model import-dronet``: DroNet's Keras weights as a weight set."""
    from a3d.nav.artifacts import load_weight_set
    from train.nav.dronet_import import import_dronet as port

    out = port(s.h5, s.out, s.steering_scale)
    ws = load_weight_set(out)
    print(f"wrote {ws.describe()}: {ws.manifest['info']['source']}")
    print(f"  {ws.manifest['info']['steering']}")
    print(f"  {ws.resolution_note()}")


def export(s: ExportSettings) -> None:
    from a3d.nav.artifacts import load_model, load_weight_set
    from train.nav.checkpoint import load_road_pose_head, save_road_pose_head
    from train.nav.export import export_weight_set

    ws = load_weight_set(s.weights)
    export_weight_set(
        load_model(s.weights),
        s.out,
        trained=ws.trained,
        info=ws.manifest.get("info"),
        resolutions_px=ws.resolutions_px,
        crop=ws.crop,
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
        crop = s.crop or engine.crop
        rows = evaluate_grid(engine, data, quiet=s.quiet, crop=crop)
        desc = engine.describe()
    if s.json:
        json.dump([{**m.as_json(), "crop": crop} for m in rows], sys.stdout, indent=2)
        print()
        return
    print(f"{desc}\non {source}, {crop} crop, in {time.monotonic() - t0:.0f} s\n")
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
    """The recipe on frames rendered as training goes, a weight set fine-tuned on the
    shards of ``--data`` (with replay), or round 0's configuration on those shards."""
    from train.nav.pipeline import train_and_export

    s.check()  # before the validation frames render
    if s.fine_tunes:
        finetune_on_shards(s)
        return
    if not s.data:
        train_rendered(s)
        return
    resume = None
    extra: dict[str, Any] = {}
    if s.resume:
        from train.nav.checkpoint import load_checkpoint

        resume, extra = load_checkpoint(s.out)
    train_and_export(
        s.train_config(),
        [p for d in s.data for p in split_shards(d, "train")],
        [p for d in s.data for p in split_shards(d, "val")],
        s.out,
        resume=resume,
        checkpoint_extra=extra,
        quiet=s.quiet,
    )


def finetune_on_shards(s: NavTrainSettings) -> None:
    """``--from-weights W --data DIR...``: W fine-tuned on the frames, with replay."""
    from train.nav.finetune import DEFAULT_REPLAY_FRAC, finetune, replay_frames, trained_sampling
    from train.nav.recipe import PRESETS

    start = s.start_weights
    assert start is not None  # s.fine_tunes
    recipe = PRESETS[s.preset_name]
    seed = s.training_seed
    train_shards = [p for d in s.data for p in split_shards(d, "train")]
    val_shards = [p for d in s.data for p in split_shards(d, "val")]
    frac = DEFAULT_REPLAY_FRAC if s.replay_frac is None else s.replay_frac

    def replay(n: int) -> Any:
        if n == 0:
            return None
        routes, _ = route_sets(s.train_routes, s.curvy_routes, s.val_routes, seed)
        # Other frames than the recipe's own (seed + 7), on the same routes and sampling.
        sample, labels = trained_sampling(start, recipe.sample, recipe.labels)
        return replay_frames(s.out, routes, n, seed + 7, sample, labels)

    finetune(
        s.finetune_config(),
        start,
        train_shards,
        val_shards,
        s.out,
        replay,
        frac,
        resume=s.resume,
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
