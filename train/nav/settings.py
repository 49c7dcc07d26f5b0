"""The options of ``a3d model info|dataset|export|eval|flight-check``, declared once as
the fields of their settings dataclasses (``a3d model train``'s are in
:mod:`train.nav.train_settings`), and the look-ahead labels they share.

Light on imports: the ``a3d`` parser is built from these classes, and ``a3d --help``
must not load torch or the renderer.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from a3d.crops import CROPS
from a3d.engine_kinds import ENGINE_KINDS
from a3d.options.settings import option
from a3d.options.types import (
    COUNT,
    COUNT_OR_ZERO,
    FRACTION,
    POSITIVE,
    POSITIVE_S,
    SEED,
    Number,
    count,
    input_dir,
    input_file,
    name_or_text_file,
    output_path,
    seconds,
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
FLIGHT_LOG = input_file("flight log")
FROM_LOGS = "from flight logs"
#: what the ``from flight logs`` group of ``a3d model dataset`` does
FROM_LOGS_NOTE = (
    "label the camera frames of flight logs (recorded with --log-frames png|jpeg) with "
    "the steering and collision labels at the pose each was captured from"
)

TRAIN_ROUTES = option("generated roads", type=COUNT_OR_ZERO)
CURVY_ROUTES = option("generated curvy paths (tight, sharp bends)", type=COUNT_OR_ZERO)
VAL_ROUTES = option("validation routes of each family", type=COUNT)
LABEL_M = Number(lo=0.5, hi=100.0)
LABEL_OPTIONS_NOTE = (
    "nearer points centre harder and weave at long latencies "
    "(experiments/2026-12-24-imperfect-perceiver.md)"
)


def label_near(note: str) -> dict[str, Any]:
    """``--label-near-m``: the steering label's near look-ahead point (LabelConfig), the
    same flag for training and for scoring; ``note`` says what it does in this command."""
    return option(
        f"the steering label's near look-ahead point in m; {note} (default: 8)", type=LABEL_M
    )


LABEL_FAR = option("the steering label's far look-ahead point in m (default: 16)", type=LABEL_M)


def _json(what: str) -> Any:
    return field(default=False, metadata=option(f"print {what}", negatable=False))


@dataclass(frozen=True, kw_only=True)
class InfoSettings:
    weights: Path | None = field(
        default=None, metadata=option("weight-set folder (default: shipped)", type=WEIGHTS)
    )
    json: bool = _json("the description as JSON")


@dataclass(frozen=True, kw_only=True)
class DatasetSettings:
    out: Path = field(
        default=DEFAULT_DATASET_DIR,
        metadata=option("output folder", type=output_path("dataset folder", folder=True)),
    )
    train_routes: int = field(default=DEFAULT_TRAIN_ROUTES, metadata=TRAIN_ROUTES)
    curvy_routes: int = field(default=DEFAULT_CURVY_ROUTES, metadata=CURVY_ROUTES)
    val_routes: int = field(default=DEFAULT_VAL_ROUTES, metadata=VAL_ROUTES)
    seed: int = field(default=0, metadata=option("first route seed; training seed", type=SEED))
    train_frames: int = field(
        default=8000, metadata=option("training frames to render", type=COUNT)
    )
    val_frames: int = field(
        default=DEFAULT_VAL_FRAMES, metadata=option("validation frames to render", type=COUNT)
    )
    from_dronet: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "read DroNet's dataset folders instead (training/ validation/ testing/ of "
            "experiments with images/ and sync_steering.txt or labels.txt; steering negated "
            "to right positive, radians); repeatable",
            repeat=True,
            type=input_dir("DroNet dataset folder"),
            metavar="DIR",
            to_field=tuple,
        ),
    )
    format: str = field(
        default="a3d",
        metadata=option(
            "write the project's .npz shards, or DroNet's folders (left-positive steering "
            "in sync_steering.txt, 0/1 in labels.txt, 448 px grayscale png) to share",
            choices=("a3d", "dronet"),
        ),
    )
    from_log: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "a flight log (.mcap) to label; repeatable",
            repeat=True,
            type=FLIGHT_LOG,
            metavar="LOG",
            to_field=tuple,
            group=FROM_LOGS,
        ),
    )
    log_route: str | None = field(
        default=None,
        metadata=option(
            "the road's centreline: a route file (its obstacles give collision labels), or "
            "a road drawn on a map, .gpx or QGroundControl .plan (default: the smoothed mean "
            "track of the --centreline-log flights, which must have flown the road's centre)",
            flag="--route",
            type=ROUTE_FILE,
            metavar="FILE",
            group=FROM_LOGS,
        ),
    )
    centreline_log: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "without --route: the flights whose mean track is the centreline; repeatable "
            "(default: every --from-log)",
            repeat=True,
            type=FLIGHT_LOG,
            metavar="LOG",
            to_field=tuple,
            group=FROM_LOGS,
        ),
    )
    centreline_sigma_m: float | None = field(
        default=None,
        metadata=option(
            "the Gaussian the centreline is smoothed with along the road (default: 2 m for "
            "a flown track, 1 m for a drawn road)",
            type=Number(lo=0.0, hi=20.0, unit="m"),
            group=FROM_LOGS,
        ),
    )
    road_width_m: float | None = field(
        default=None,
        metadata=option(
            "the road's width for a drawn or flown centreline, a route file has its own "
            "(default: 4 m)",
            type=Number(lo=1.0, hi=30.0, unit="m"),
            group=FROM_LOGS,
        ),
    )
    pose: str = field(
        default="auto",
        metadata=option(
            "where the pose comes from: the simulator's truth (/sim/vehicle_pose), the "
            "autopilot's local (/vehicle/state) or global position (/vehicle/location); auto: "
            "sim when logged, gps for a drawn road, else local",
            choices=("auto", "sim", "local", "gps"),
            group=FROM_LOGS,
        ),
    )
    collision: str = field(
        default="auto",
        metadata=option(
            "collision labels from the route file's obstacles, from --collision-marks, or "
            "none (the collision loss is masked); auto: marks if given, else route for a route "
            "file, else none",
            choices=("auto", "route", "marks", "none"),
            group=FROM_LOGS,
        ),
    )
    collision_marks: Path | None = field(
        default=None,
        metadata=option(
            "lines log,start_s,end_s: intervals (seconds from the log's first message) "
            "flown towards an obstacle; the frames of a marked log outside them are labelled 0",
            type=input_file("collision marks", text=True),
            metavar="CSV",
            group=FROM_LOGS,
        ),
    )
    max_pose_age_s: float = field(
        default=0.2,
        metadata=option(
            "a frame whose nearest pose is older (or newer) than this is dropped",
            type=POSITIVE_S,
            group=FROM_LOGS,
        ),
    )
    max_offset_m: float | None = field(
        default=None,
        metadata=option(
            "frames farther from the centreline are dropped (default: half the road width)",
            type=POSITIVE,
            group=FROM_LOGS,
        ),
    )
    min_altitude_m: float = field(
        default=1.0,
        metadata=option(
            "frames lower (take-off, landing) are dropped",
            type=Number(lo=0.0, hi=100.0, unit="m"),
            group=FROM_LOGS,
        ),
    )
    every_s: float = field(
        default=0.0,
        metadata=option(
            "keep at most one frame per this many seconds (0: all)",
            type=seconds(zero_ok=True),
            group=FROM_LOGS,
        ),
    )
    val_frac: float = field(
        default=0.1,
        metadata=option(
            "share of each log (in blocks of 10 s) kept for validation",
            type=FRACTION,
            group=FROM_LOGS,
        ),
    )


@dataclass(frozen=True, kw_only=True)
class ImportDronetSettings:
    # None: the published real-world weights shipped in train/nav/third_party/dronet
    h5: Path | None = field(
        default=None,
        metadata=option(
            "Keras weights of DroNet's resnet8 (default: the published ones, shipped)",
            positional=True,
            type=input_file("DroNet weights"),
            metavar="H5",
        ),
    )
    out: Path = field(
        metadata=option("destination folder", type=output_path("weight-set folder", folder=True))
    )
    steering_scale: float = field(
        default=1.0,
        metadata=option(
            "steering in rad = -SCALE x DroNet's output (its unit is the Udacity car's "
            "steering-wheel angle in rad; its authors fly it as a yaw command clipped to "
            "[-1, 1]) (default: 1)",
            type=Number(lo=0.01, hi=10.0),
        ),
    )


@dataclass(frozen=True, kw_only=True)
class ExportSettings:
    weights: Path | None = field(
        default=None, metadata=option("source weight set (default: shipped)", type=WEIGHTS)
    )
    out: Path = field(
        metadata=option("destination folder", type=output_path("weight-set folder", folder=True))
    )


@dataclass(frozen=True, kw_only=True)
class EvalSettings:
    # () for the default: campus, coastline and generated routes from held-out seeds
    routes: tuple[str, ...] = field(
        default=(),
        metadata=option(
            "route name or file to evaluate on; repeatable (default: campus, coastline "
            "and two generated routes from held-out seeds)",
            flag="--route",
            repeat=True,
            type=ROUTE_FILE,
            to_field=tuple,
        ),
    )
    data: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "evaluate on these .npz shards instead (repeatable)",
            repeat=True,
            nargs="+",
            type=input_file("shard"),
            metavar="SHARD",
            to_field=tuple,
        ),
    )
    other_looks: int | None = field(
        default=None,
        metadata=option(
            "evaluate on N held-out generated routes with random looks instead "
            "(sim.world.generator.other_look_routes)",
            type=COUNT,
            metavar="N",
        ),
    )
    frames: int = field(
        default=DEFAULT_EVAL_FRAMES,
        metadata=option("frames in all (spread by length)", type=count(2)),
    )
    label_near_m: float | None = field(
        default=None,
        metadata=label_near(
            "score against the label a model was trained to (its manifest's "
            "info.recipe.labels; the targets are stated for the default)"
        ),
    )
    label_far_m: float | None = field(default=None, metadata=LABEL_FAR)
    # None: the weight set's own crop
    crop: str | None = field(
        default=None,
        metadata=option(
            "how a frame is cut before the model: DroNet's (resized to 320 x 240, the "
            "bottom-centre 200 x 200) or the project's centre square (default: the weight "
            "set's)",
            choices=CROPS,
        ),
    )
    engine: str = field(default="onnx", metadata=option("inference engine", choices=ENGINE_KINDS))
    threads: int = field(default=1, metadata=option("inference threads", type=COUNT))
    weights: Path | None = field(
        default=None, metadata=option("weight-set folder (default: shipped)", type=WEIGHTS)
    )
    json: bool = _json("a JSON list instead of a table")
    quiet: bool = field(default=False, metadata=option("no progress bar", negatable=False))


@dataclass(frozen=True, kw_only=True)
class FlightCheckSettings:
    log: Path = field(
        metadata=option(
            "flight log (.mcap) of a3d hil run", positional=True, type=input_file("flight log")
        )
    )
    route: str | None = field(
        default=None,
        metadata=option("route name or file (default: the one in the log)", type=ROUTE_FILE),
    )
    each_decision: bool = field(
        default=False,
        metadata=option("print every decision", aliases=("--trace",), negatable=False),
    )
    label_near_m: float | None = field(
        default=None, metadata=label_near("the label the decisions are compared with")
    )
    label_far_m: float | None = field(default=None, metadata=LABEL_FAR)


class Labelled(Protocol):
    """Settings with ``--label-near-m``/``--label-far-m``."""

    @property
    def label_near_m(self) -> float | None: ...

    @property
    def label_far_m(self) -> float | None: ...


def label_config(s: Labelled, base: LabelConfig | None = None) -> LabelConfig:
    """The LabelConfig of ``--label-near-m``/``--label-far-m`` over ``base`` (default:
    the default labels); ``base`` itself when neither flag is given."""
    from sim.world.labels import LabelConfig

    base = base or LabelConfig()
    near, far = s.label_near_m, s.label_far_m
    if near is None and far is None:
        return base
    return replace(
        base,
        lookahead_m=base.lookahead_m if near is None else near,
        far_lookahead_m=base.far_lookahead_m if far is None else far,
    )


def labels_given(s: Labelled) -> bool:
    return s.label_near_m is not None or s.label_far_m is not None


def describe_labels(labels: LabelConfig) -> str:
    return f"near {labels.lookahead_m:g} m, far {labels.far_lookahead_m:g} m"
