"""``a3d model train``: the recipe (or shards) to a weight set, with the command line's
overrides of the recipe (:mod:`train.nav.recipe`).

Heavy imports (torch, the renderer) happen inside the handlers so that ``a3d --help``
stays fast.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from a3d.cli.model import (
    DEFAULT_TRAIN_DIR,
    DEFAULT_VAL_FRAMES,
    LABEL_OPTIONS_NOTE,
    WEIGHTS,
    add_label_args,
    add_route_args,
    label_config,
    labels_given,
    route_sets,
    sample_config,
    split_shards,
)
from a3d.errors import ConfigError
from a3d.options.types import COUNT, COUNT_OR_ZERO, FRACTION, Number, input_dir, output_path


def register_train(msub: argparse._SubParsersAction[Any]) -> None:
    """The ``a3d model train`` subcommand and its options."""
    tr = msub.add_parser(
        "train",
        help="train (the shipped recipe, or on shards), write curves and a weight set",
        description="Train DroNet+SPP (DroNet's loss and beta schedule, label-balanced "
        "batches, a random resolution per batch, JPEG augmentation) and export the weight "
        "set. Without --data this is a recipe of train.nav.recipe (--preset): frames "
        "rendered as training goes, then DAgger rounds that fly the candidate in virtual "
        "time and train on where it went; the shipped one fine-tunes model v2's weights "
        "(train/nav/weights/v2, or --from-weights). Checkpoints after every epoch, "
        "--resume goes on after an interruption.",
    )
    tr.add_argument(
        "--data",
        type=input_dir("dataset folder"),
        action="append",
        default=None,
        help="train on the shards of this dataset folder (train/, val/) instead; "
        "repeatable (their frames together); with --from-weights: fine-tune those weights "
        "on them, mixed with a rendered replay share (--replay-frac)",
    )
    tr.add_argument(
        "--replay-frac",
        type=FRACTION,
        default=None,
        help="with --from-weights and --data: the share of the mix that is frames of the "
        "old training distribution, rendered once on the recipe's generated routes with "
        "the sampling the weights were trained with, so the old roads are not forgotten "
        "(default: 0.1, train.nav.finetune.DEFAULT_REPLAY_FRAC; 0: the new frames alone)",
    )
    tr.add_argument(
        "--out",
        type=output_path("model folder", folder=True),
        default=DEFAULT_TRAIN_DIR,
        help="output folder",
    )
    add_route_args(tr, recipe_seed=True)
    tr.add_argument("--epochs", type=COUNT, default=None, help="epochs (default: the recipe's)")
    tr.add_argument(
        "--steps-per-epoch",
        type=COUNT,
        default=None,
        help="steps per epoch (default: the recipe's)",
    )
    tr.add_argument(
        "--batch-size", type=COUNT, default=None, help="frames per step (default: the recipe's)"
    )
    tr.add_argument("--pool-size", type=COUNT, default=None, help="rendered frames held in memory")
    tr.add_argument(
        "--pool-refresh", type=COUNT_OR_ZERO, default=None, help="rendered frames replaced per step"
    )
    tr.add_argument(
        "--val-frames", type=COUNT, default=DEFAULT_VAL_FRAMES, help="rendered validation frames"
    )
    tr.add_argument("--threads", type=COUNT, default=2, help="torch threads")
    tr.add_argument(
        "--preset",
        default=None,
        choices=("shipped", "scratch", "short", "teach", "dronet-trunk"),
        help="recipe: the shipped weights' (one DAgger round from model v2's, ~15 min on 2 "
        "cores), the full one from scratch (about 80 min), a minutes-long one (tests), "
        "the fine-tune of a new road's frames, 10 epochs x 100 steps of 32 frames (the "
        "default with --from-weights and --data; docs/teach_your_road.md), or v3's way "
        "from the original DroNet's real-world trunk (v2's round 0, then the shipped DAgger "
        "round)",
    )
    tr.add_argument(
        "--init-trunk",
        default=None,
        metavar="published|DIR",
        help="round 0 starts its trunk (10 convolutions, 6 batch norms) from DroNet's "
        "published real-world weights or from a weight set, with new heads (default: the "
        "recipe's; --preset dronet-trunk: published)",
    )
    tr.add_argument(
        "--trunk-lr-scale",
        type=FRACTION,
        default=None,
        help="the trunk's learning rate as a share of the heads', in every round; 0 "
        "freezes it, its batch norms' statistics too (default: the recipe's, 1)",
    )
    tr.add_argument(
        "--rounds", type=COUNT_OR_ZERO, default=None, help="DAgger rounds after round 0"
    )
    tr.add_argument(
        "--from-weights",
        type=WEIGHTS,
        default=None,
        help="skip round 0: the DAgger rounds fine-tune this weight set (default: the "
        "recipe's parent, model v2 in train/nav/weights/v2 for --preset shipped, the shipped "
        "weights for teach; none for scratch and short); with --data: fine-tune it on "
        "those frames (teach it a road)",
    )
    tr.add_argument(
        "--finetune-lr",
        type=Number(lo=1e-7, hi=1e-1),
        default=None,
        help="peak learning rate of each DAgger round, cosine-decayed like round 0's "
        "(default: the recipe's, 3e-4)",
    )
    tr.add_argument(
        "--finetune-epochs",
        type=COUNT,
        default=None,
        help="epochs of each DAgger round (default: the recipe's)",
    )
    tr.add_argument(
        "--visited-frac",
        type=FRACTION,
        default=None,
        help="share of a DAgger round's frames rendered at poses the previous round's "
        "flights visited; 0: a plain continuation, the rollouts still fly for their "
        "statistics (default: the recipe's, 0.3)",
    )
    tr.add_argument(
        "--label-balance",
        type=FRACTION,
        default=None,
        help="strength of the |steering| balance of the batches, 0 (none) to 1 (uniform "
        "over bins), in every round (default: the recipe's)",
    )
    tr.add_argument(
        "--random-look-frac",
        type=FRACTION,
        default=None,
        help="share of the training route variants drawn with a random look over the "
        "whole route schema (default: the recipe's)",
    )
    tr.add_argument(
        "--road-pose-weight",
        type=Number(lo=0.0, hi=10.0),
        default=None,
        help="weight of an auxiliary training target, the drone's lateral offset (in "
        "half widths) and heading error on the road, read from the same features as "
        "steering; in every round (default: the recipe's, 0: none)",
    )
    tr.add_argument(
        "--dropout",
        type=FRACTION,
        default=None,
        help="dropout before the steering and collision heads, in every round; it "
        "shrinks the trained heads' outputs towards 0 as a ridge penalty would "
        "(default: the recipe's, DroNet's 0.5)",
    )
    tr.add_argument(
        "--appearance-strength",
        type=Number(lo=0.0, hi=1.5),
        default=None,
        help="width of the training frames' random light, haze, blur and noise, 0 to 1.5 "
        "(default: the recipe's)",
    )
    tr.add_argument(
        "--teacher",
        type=WEIGHTS,
        action="append",
        default=None,
        help="a trained weight set whose prediction the targets move towards (knowledge "
        "distillation); repeat for an ensemble, whose mean is used; the same ones again "
        "with --resume",
    )
    tr.add_argument(
        "--teacher-weight",
        type=FRACTION,
        default=None,
        help="share of the teachers' mean prediction in the steering and collision "
        "targets, in every round (default: 1 with --teacher, the teachers alone)",
    )
    add_label_args(
        tr,
        LABEL_OPTIONS_NOTE + "; `a3d model eval` and `a3d model flight-check` score "
        "against the default label unless given the same flags",
    )
    tr.add_argument("--resume", action="store_true", help="go on from the checkpoints in --out")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=_train)


def train_config(ns: argparse.Namespace) -> Any:
    """Round 0's training configuration of the chosen recipe, with the given overrides."""
    from dataclasses import replace

    from train.nav.recipe import PRESETS

    cfg = replace(PRESETS[preset_of(ns)].first, threads=ns.threads, seed=ns.seed)
    for field in (
        "epochs",
        "steps_per_epoch",
        "batch_size",
        "pool_size",
        "pool_refresh",
        "label_balance",
        "road_pose_weight",
        "dropout",
        "trunk_lr_scale",
    ):
        value = getattr(ns, field, None)
        if value is not None:
            cfg = replace(cfg, **{field: value})
    return cfg


def recipe_of(ns: argparse.Namespace) -> Any:
    """The chosen recipe with the command line's overrides: round 0's, --rounds, the
    DAgger rounds' learning rate, epochs and visited share, and the balance, the
    road-pose weight and the training frames' looks, which hold for every round."""
    from dataclasses import replace

    from train.nav.recipe import PRESETS

    recipe = replace(PRESETS[preset_of(ns)], first=train_config(ns))
    for field, name in (
        ("label_balance", "label_balance"),
        ("road_pose_weight", "road_pose_weight"),
        ("dropout", "dropout"),
        ("trunk_lr_scale", "trunk_lr_scale"),
        ("lr", "finetune_lr"),
        ("epochs", "finetune_epochs"),
    ):
        if getattr(ns, name, None) is not None:
            finetune = replace(recipe.finetune, **{field: getattr(ns, name)})
            recipe = replace(recipe, finetune=finetune)
    if getattr(ns, "visited_frac", None) is not None:
        recipe = replace(recipe, visited_frac=ns.visited_frac)
    for field in ("random_look_frac", "appearance_strength"):
        if getattr(ns, field, None) is not None:
            recipe = replace(recipe, sample=replace(recipe.sample, **{field: getattr(ns, field)}))
    teachers = tuple(Path(t) for t in getattr(ns, "teacher", None) or ())
    weight = getattr(ns, "teacher_weight", None)
    if weight is not None and not teachers:
        raise ConfigError("--teacher-weight needs at least one --teacher")
    if teachers:
        share = 1.0 if weight is None else weight
        if share <= 0:
            raise ConfigError("--teacher-weight must be above 0 with --teacher")
        recipe = replace(
            recipe,
            teachers=teachers,
            first=replace(recipe.first, teacher_weight=share),
            finetune=replace(recipe.finetune, teacher_weight=share),
        )
    recipe = replace(recipe, labels=label_config(ns, recipe.labels))
    if getattr(ns, "init_trunk", None) is not None:
        # round 0 is trained from the trunk, so the recipe's parent (v2) is not copied in
        recipe = replace(recipe, trunk_from=_trunk_source(ns.init_trunk), parent=None)
    if ns.rounds is not None:
        if ns.rounds < 0:
            raise ConfigError(f"--rounds must be >= 0, got {ns.rounds}")
        recipe = replace(recipe, rounds=ns.rounds)
    return recipe


def _trunk_source(text: str) -> str:
    """``published`` or a weight set's folder (checked now, before any work)."""
    from a3d.nav.artifacts import load_weight_set
    from train.nav.dronet_import import PUBLISHED

    if text == PUBLISHED:
        return text

    load_weight_set(text).verify()
    return text


def train_rendered(ns: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The recipe on frames rendered as training goes; validation frames rendered once."""
    from train.nav.dataset import sample_frames
    from train.nav.recipe import frames_to_dataset, run_recipe

    train, val = route_sets(ns.train_routes, ns.curvy_routes, ns.val_routes, ns.seed)
    recipe = recipe_of(ns)
    t0 = time.monotonic()
    val_data = frames_to_dataset(
        list(sample_frames(val, ns.val_frames, ns.seed + 1, sample_config(), labels=recipe.labels)),
        "rendered validation frames",
    )
    print(f"{len(val_data)} validation frames rendered in {time.monotonic() - t0:.0f} s")
    return run_recipe(
        recipe,
        out,
        train,
        val_data,
        seed=ns.seed,
        threads=ns.threads,
        resume=ns.resume,
        quiet=ns.quiet,
        from_weights=ns.from_weights,
    )


def check_resumable(out: Path) -> None:
    """``--resume`` needs a run to go on from: a round's checkpoint or weight set in
    ``out`` (else it would start from scratch without a word)."""
    from a3d.nav.artifacts import MANIFEST_NAME
    from train.nav.checkpoint import CHECKPOINT_NAME

    if not any(any(out.glob(f"round-*/{name}")) for name in (CHECKPOINT_NAME, MANIFEST_NAME)):
        raise ConfigError(
            f"--resume: nothing to resume in {out} (no round-K/{CHECKPOINT_NAME} or "
            f"{MANIFEST_NAME}); drop --resume to start a run there"
        )


def finetune_config(ns: argparse.Namespace) -> Any:
    """The preset's fine-tuning configuration with the command line's overrides (the
    epochs of --epochs or --finetune-epochs, the learning rate of --finetune-lr)."""
    from dataclasses import replace

    from train.nav.recipe import PRESETS

    cfg = replace(PRESETS[preset_of(ns)].finetune, threads=ns.threads, seed=ns.seed)
    for field, name in (
        ("epochs", "epochs"),
        ("epochs", "finetune_epochs"),
        ("lr", "finetune_lr"),
        ("steps_per_epoch", "steps_per_epoch"),
        ("batch_size", "batch_size"),
        ("label_balance", "label_balance"),
        ("road_pose_weight", "road_pose_weight"),
        ("dropout", "dropout"),
    ):
        value = getattr(ns, name, None)
        if value is not None:
            cfg = replace(cfg, **{field: value})
    return cfg


def _finetune(ns: argparse.Namespace) -> int:
    """``--from-weights W --data DIR...``: W fine-tuned on the frames, with replay."""
    from train.nav.finetune import (
        DEFAULT_REPLAY_FRAC,
        finetune,
        replay_frames,
        trained_sampling,
    )
    from train.nav.recipe import PRESETS

    recipe = PRESETS[preset_of(ns)]
    cfg = finetune_config(ns)
    train_shards = [p for d in ns.data for p in split_shards(d, "train")]
    val_shards = [p for d in ns.data for p in split_shards(d, "val")]
    frac = DEFAULT_REPLAY_FRAC if ns.replay_frac is None else ns.replay_frac

    def replay(n: int) -> Any:
        if n == 0:
            return None
        routes, _ = route_sets(ns.train_routes, ns.curvy_routes, ns.val_routes, ns.seed)
        # Other frames than the recipe's own (seed + 7), on the same routes and sampling.
        sample, labels = trained_sampling(ns.from_weights, recipe.sample, recipe.labels)
        return replay_frames(ns.out, routes, n, ns.seed + 7, sample, labels)

    finetune(
        cfg,
        ns.from_weights,
        train_shards,
        val_shards,
        ns.out,
        replay,
        frac,
        resume=ns.resume,
        quiet=ns.quiet,
    )
    return 0


def preset_of(ns: argparse.Namespace) -> str:
    """The recipe's name: ``--preset``, else ``teach`` for a fine-tune of a weight set on
    a new road's frames (--from-weights and --data), else ``shipped``."""
    if ns.preset is not None:
        return str(ns.preset)
    fine_tune = getattr(ns, "data", None) is not None and ns.from_weights is not None
    return "teach" if fine_tune else "shipped"


def _train(ns: argparse.Namespace) -> int:
    from train.nav.pipeline import train_and_export
    from train.nav.recipe import PRESETS

    ns.preset = preset_of(ns)
    if ns.seed is None:
        ns.seed = PRESETS[ns.preset].seed
    if ns.data is not None and ns.preset == "teach" and ns.from_weights is None:
        ns.from_weights = PRESETS["teach"].parent  # the shipped weights
    if ns.replay_frac is not None and (ns.data is None or ns.from_weights is None):
        raise ConfigError(
            "--replay-frac mixes replay into a fine-tune: give --from-weights and --data"
        )
    if ns.data is not None and labels_given(ns):
        raise ConfigError(
            "--data holds its labels; --label-near-m/--label-far-m label rendered frames"
        )
    if ns.data is not None and ns.teacher:
        raise ConfigError("--teacher distils into the rendered recipe, not --data")
    if ns.data is not None and ns.init_trunk is not None:
        raise ConfigError("--init-trunk starts the rendered recipe's round 0, not --data")
    if ns.data is not None and ns.from_weights is not None:
        return _finetune(ns)
    if ns.data is None:
        recipe_of(ns).check_start(ns.from_weights)  # before the validation frames render
        if ns.resume:
            check_resumable(ns.out)
        train_rendered(ns, ns.out)
        return 0
    cfg = train_config(ns)
    resume = None
    extra: dict[str, Any] = {}
    if ns.resume:
        from train.nav.checkpoint import load_checkpoint

        resume, extra = load_checkpoint(ns.out)
    train_and_export(
        cfg,
        [p for d in ns.data for p in split_shards(d, "train")],
        [p for d in ns.data for p in split_shards(d, "val")],
        ns.out,
        resume=resume,
        checkpoint_extra=extra,
        quiet=ns.quiet,
    )
    return 0
