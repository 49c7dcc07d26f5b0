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

from a3d.engine_kinds import ENGINE_KINDS
from a3d.options.settings import option
from a3d.options.types import (
    COUNT,
    COUNT_OR_ZERO,
    SEED,
    Number,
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
