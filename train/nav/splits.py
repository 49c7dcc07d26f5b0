"""Which routes and frames train, validate and evaluate the navigation model: generated
roads and curvy paths from training seeds, validation from other seeds of the same
range, evaluation on the shipped routes and generated routes of held-out seeds."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from a3d.errors import ConfigError
from train.nav.settings import (
    DEFAULT_EVAL_GENERATED,
    DEFAULT_EVAL_ROUTES,
    EVAL_SEED,
    VAL_SEED_OFFSET,
    describe_labels,
)

if TYPE_CHECKING:
    from sim.world.labels import LabelConfig
    from train.nav.data import NavDataset
    from train.nav.dataset import SampleConfig


def sample_config() -> SampleConfig:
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


def split_shards(folder: Path, split: str) -> list[Path]:
    paths = sorted((folder / split).glob("*.npz"))
    if split == "train" and not paths:
        raise ConfigError(
            f"no training shards in {folder / split}; "
            f"make them with `a3d model dataset --out {folder}`"
        )
    return paths


def eval_routes(routes: list[str] | tuple[str, ...] | None, other_looks: int = 0) -> list[Any]:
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
    routes: list[str] | tuple[str, ...] | None,
    frames: int,
    seed: int = EVAL_SEED,
    quiet: bool = True,
    other_looks: int = 0,
    labels: LabelConfig | None = None,
) -> tuple[NavDataset, str]:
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


def warn_if_trained_to_other_labels(weights: Path | None, labels: LabelConfig) -> None:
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
