"""``a3d model dataset --from-log LOG ...`` / ``--from-dronet DIR`` / ``--format dronet``:
training data from flight logs and DroNet's dataset folders, and DroNet's folders as an
output, beside the rendered datasets of :mod:`a3d.cli.model`. The logic is in
:mod:`train.nav.log_dataset` and :mod:`train.nav.dronet_folders`."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from a3d.errors import ConfigError
from a3d.options.types import (
    FRACTION,
    POSITIVE,
    POSITIVE_S,
    Number,
    input_dir,
    input_file,
    name_or_text_file,
    seconds,
)

LOG = input_file("flight log")


def add_format_args(ds: argparse.ArgumentParser) -> None:
    ds.add_argument(
        "--from-dronet",
        type=input_dir("DroNet dataset folder"),
        action="append",
        metavar="DIR",
        help="read DroNet's dataset folders instead (training/ validation/ testing/ of "
        "experiments with images/ and sync_steering.txt or labels.txt; steering negated to "
        "right positive, radians); repeatable",
    )
    ds.add_argument(
        "--format",
        choices=("a3d", "dronet"),
        default="a3d",
        help="write the project's .npz shards, or DroNet's folders (left-positive steering "
        "in sync_steering.txt, 0/1 in labels.txt, 448 px grayscale png) to share",
    )


def add_log_args(ds: argparse.ArgumentParser) -> None:
    g = ds.add_argument_group(
        "from flight logs",
        "label the camera frames of flight logs (recorded with --log-frames png|jpeg) with "
        "the steering and collision labels at the pose each was captured from",
    )
    g.add_argument(
        "--from-log",
        type=LOG,
        action="append",
        metavar="LOG",
        help="a flight log (.mcap) to label; repeatable",
    )
    g.add_argument(
        "--route",
        type=name_or_text_file("route file"),
        dest="log_route",
        metavar="FILE",
        help="the road's centreline: a route file (its obstacles give collision labels), or "
        "a road drawn on a map, .gpx or QGroundControl .plan (default: the smoothed mean "
        "track of the --centreline-log flights, which must have flown the road's centre)",
    )
    g.add_argument(
        "--centreline-log",
        type=LOG,
        action="append",
        metavar="LOG",
        help="without --route: the flights whose mean track is the centreline; repeatable "
        "(default: every --from-log)",
    )
    g.add_argument(
        "--centreline-sigma-m",
        type=Number(lo=0.0, hi=20.0, unit="m"),
        default=None,
        help="the Gaussian the centreline is smoothed with along the road (default: 2 m for "
        "a flown track, 1 m for a drawn road)",
    )
    g.add_argument(
        "--road-width-m",
        type=Number(lo=1.0, hi=30.0, unit="m"),
        default=None,
        help="the road's width for a drawn or flown centreline, a route file has its own "
        "(default: 4 m)",
    )
    g.add_argument(
        "--pose",
        choices=("auto", "sim", "local", "gps"),
        default="auto",
        help="where the pose comes from: the simulator's truth (/sim/vehicle_pose), the "
        "autopilot's local (/vehicle/state) or global position (/vehicle/location); auto: "
        "sim when logged, gps for a drawn road, else local",
    )
    g.add_argument(
        "--collision",
        choices=("auto", "route", "marks", "none"),
        default="auto",
        help="collision labels from the route file's obstacles, from --collision-marks, or "
        "none (the collision loss is masked); auto: marks if given, else route for a route "
        "file, else none",
    )
    g.add_argument(
        "--collision-marks",
        type=input_file("collision marks", text=True),
        metavar="CSV",
        help="lines log,start_s,end_s: intervals (seconds from the log's first message) "
        "flown towards an obstacle; the frames of a marked log outside them are labelled 0",
    )
    g.add_argument(
        "--max-pose-age-s",
        type=POSITIVE_S,
        default=0.2,
        help="a frame whose nearest pose is older (or newer) than this is dropped",
    )
    g.add_argument(
        "--max-offset-m",
        type=POSITIVE,
        default=None,
        help="frames farther from the centreline are dropped (default: half the road width)",
    )
    g.add_argument(
        "--min-altitude-m",
        type=Number(lo=0.0, hi=100.0, unit="m"),
        default=1.0,
        help="frames lower (take-off, landing) are dropped",
    )
    g.add_argument(
        "--every-s",
        type=seconds(zero_ok=True),
        default=0.0,
        help="keep at most one frame per this many seconds (0: all)",
    )
    g.add_argument(
        "--val-frac",
        type=FRACTION,
        default=0.1,
        help="share of each log (in blocks of 10 s) kept for validation",
    )


def dataset_from_logs(ns: argparse.Namespace, out: Path) -> None:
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

    logs: list[Path] = ns.from_log
    if ns.log_route and ns.centreline_log:
        raise ConfigError("--centreline-log makes the centreline from flights; not with --route")
    label = LogLabelConfig(
        labels=LabelConfig(),
        max_pose_age_s=ns.max_pose_age_s,
        max_offset_m=ns.max_offset_m,
        min_altitude_m=ns.min_altitude_m,
        every_s=ns.every_s,
    )
    if ns.log_route:
        sigma = DEFAULT_DRAWN_SIGMA_M if ns.centreline_sigma_m is None else ns.centreline_sigma_m
        centreline = centreline_route(ns.log_route, ns.road_width_m, sigma)
        if ns.road_width_m is not None and centreline.kind == "file":
            raise ConfigError(f"{ns.log_route} has its own road width; drop --road-width-m")
    else:
        sigma = DEFAULT_TRACK_SIGMA_M if ns.centreline_sigma_m is None else ns.centreline_sigma_m
        width = DEFAULT_ROAD_WIDTH_M if ns.road_width_m is None else ns.road_width_m
        sources = ns.centreline_log or logs
        centreline = flown_centreline(sources, ns.pose, width, sigma, ns.min_altitude_m)
        print(
            f"centreline: the mean track of {len(sources)} flight(s), "
            f"{centreline.route.length_m:.0f} m, smoothed over {sigma:g} m"
        )
    cfg = LogDatasetConfig(label=label, pose=ns.pose, collision=ns.collision, val_frac=ns.val_frac)
    m = write_log_dataset(logs, out, centreline, cfg, ns.collision_marks)
    dropped = sum(sum(r["dropped"].values()) for r in m["logs"])
    print(
        f"{out}: {m['train_frames']} training and {m['val_frames']} validation frames "
        f"from {len(logs)} log(s) ({dropped} dropped), collision labels: "
        f"{m['collision_labels']}; {m['seconds']:.0f} s"
    )


def run_dataset(ns: argparse.Namespace, rendered: Callable[[Path], None]) -> int:
    """``a3d model dataset``: from logs, from DroNet folders or ``rendered`` (the
    simulator's), into ``--out`` in the chosen ``--format``."""
    if ns.from_log and ns.from_dronet:
        raise ConfigError("give --from-log or --from-dronet, not both")
    out: Path = ns.out

    def make(into: Path) -> None:
        if ns.from_log:
            dataset_from_logs(ns, into)
        elif ns.from_dronet:
            from train.nav.dronet_folders import import_dronet

            m = import_dronet(ns.from_dronet, into)
            print(f"{into}: {m['frames']} frames of {len(m['experiments'])} DroNet experiments")
        else:
            rendered(into)

    if ns.format == "a3d":
        make(out)
        return 0
    import tempfile

    from train.nav.dronet_folders import shards_to_dronet

    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out, prefix=".shards-") as tmp:
        make(Path(tmp))
        splits = {d.name: sorted(d.glob("shard-*.npz")) for d in Path(tmp).iterdir() if d.is_dir()}
        key = "experiment" if ns.from_dronet else ("log" if ns.from_log else "route")
        written = shards_to_dronet(splits, out, name_key=key)
    print(f"{out}: DroNet folders, {sum(written.values())} frames in {len(written)} experiments")
    return 0
