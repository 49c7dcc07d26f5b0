"""The options of ``a3d model train`` as the fields of :class:`NavTrainSettings` (the
recipe's own values are the defaults of :mod:`train.nav.recipe`; a field left at None
keeps the recipe's), and the recipe they make.

Light on imports (the ``a3d`` parser is built from this class); the recipe and torch are
imported inside the methods.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from a3d.errors import ConfigError
from a3d.options.settings import option
from a3d.options.types import COUNT, COUNT_OR_ZERO, FRACTION, SEED, Number, input_dir, output_path
from train.nav.settings import (
    CURVY_ROUTES,
    DEFAULT_CURVY_ROUTES,
    DEFAULT_TRAIN_DIR,
    DEFAULT_TRAIN_ROUTES,
    DEFAULT_VAL_FRAMES,
    DEFAULT_VAL_ROUTES,
    LABEL_FAR,
    LABEL_OPTIONS_NOTE,
    TRAIN_ROUTES,
    VAL_ROUTES,
    WEIGHTS,
    label_config,
    label_near,
    labels_given,
)

if TYPE_CHECKING:
    from train.nav.loop import NavTrainConfig
    from train.nav.recipe import Recipe

PRESET_NAMES = ("shipped", "scratch", "short", "teach", "dronet-trunk")


def _recipe_s(help_text: str, kind: Any) -> Any:
    """An override of the recipe's value (None: the recipe's)."""
    return field(default=None, metadata=option(help_text, type=kind))


@dataclass(frozen=True, kw_only=True)
class NavTrainSettings:
    data: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "train on the shards of this dataset folder (train/, val/) instead; "
            "repeatable (their frames together); with --from-weights: fine-tune those weights "
            "on them, mixed with a rendered replay share (--replay-frac)",
            repeat=True,
            type=input_dir("dataset folder"),
            to_field=tuple,
        ),
    )
    replay_frac: float | None = _recipe_s(
        "with --from-weights and --data: the share of the mix that is frames of the "
        "old training distribution, rendered once on the recipe's generated routes with "
        "the sampling the weights were trained with, so the old roads are not forgotten "
        "(default: 0.1, train.nav.finetune.DEFAULT_REPLAY_FRAC; 0: the new frames alone)",
        FRACTION,
    )
    out: Path = field(
        default=DEFAULT_TRAIN_DIR,
        metadata=option("output folder", type=output_path("model folder", folder=True)),
    )
    train_routes: int = field(default=DEFAULT_TRAIN_ROUTES, metadata=TRAIN_ROUTES)
    curvy_routes: int = field(default=DEFAULT_CURVY_ROUTES, metadata=CURVY_ROUTES)
    val_routes: int = field(default=DEFAULT_VAL_ROUTES, metadata=VAL_ROUTES)
    seed: int | None = _recipe_s("first route seed; training seed (default: the recipe's)", SEED)
    epochs: int | None = _recipe_s("epochs (default: the recipe's)", COUNT)
    steps_per_epoch: int | None = _recipe_s("steps per epoch (default: the recipe's)", COUNT)
    batch_size: int | None = _recipe_s("frames per step (default: the recipe's)", COUNT)
    pool_size: int | None = _recipe_s("rendered frames held in memory", COUNT)
    pool_refresh: int | None = _recipe_s("rendered frames replaced per step", COUNT_OR_ZERO)
    val_frames: int = field(
        default=DEFAULT_VAL_FRAMES, metadata=option("rendered validation frames", type=COUNT)
    )
    threads: int = field(default=2, metadata=option("torch threads", type=COUNT))
    # None: teach for a fine-tune of --from-weights on --data, else shipped
    preset: str | None = field(
        default=None,
        metadata=option(
            "recipe: the shipped weights' (one DAgger round from model v2's, ~15 min on 2 "
            "cores), the full one from scratch (about 80 min), a minutes-long one (tests), "
            "the fine-tune of a new road's frames, 10 epochs x 100 steps of 32 frames (the "
            "default with --from-weights and --data; docs/teach_your_road.md), or v3's way "
            "from the original DroNet's real-world trunk (v2's round 0, then the shipped DAgger "
            "round)",
            choices=PRESET_NAMES,
        ),
    )
    init_trunk: str | None = field(
        default=None,
        metadata=option(
            "round 0 starts its trunk (10 convolutions, 6 batch norms) from DroNet's "
            "published real-world weights or from a weight set, with new heads (default: the "
            "recipe's; --preset dronet-trunk: published)",
            metavar="published|DIR",
        ),
    )
    trunk_lr_scale: float | None = _recipe_s(
        "the trunk's learning rate as a share of the heads', in every round; 0 "
        "freezes it, its batch norms' statistics too (default: the recipe's, 1)",
        FRACTION,
    )
    rounds: int | None = _recipe_s("DAgger rounds after round 0", COUNT_OR_ZERO)
    from_weights: Path | None = field(
        default=None,
        metadata=option(
            "skip round 0: the DAgger rounds fine-tune this weight set (default: the "
            "recipe's parent, model v2 in train/nav/weights/v2 for --preset shipped, the "
            "shipped weights for teach; none for scratch and short); with --data: fine-tune "
            "it on those frames (teach it a road)",
            type=WEIGHTS,
        ),
    )
    finetune_lr: float | None = _recipe_s(
        "peak learning rate of each DAgger round, cosine-decayed like round 0's "
        "(default: the recipe's, 3e-4)",
        Number(lo=1e-7, hi=1e-1),
    )
    finetune_epochs: int | None = _recipe_s(
        "epochs of each DAgger round (default: the recipe's)", COUNT
    )
    visited_frac: float | None = _recipe_s(
        "share of a DAgger round's frames rendered at poses the previous round's "
        "flights visited; 0: a plain continuation, the rollouts still fly for their "
        "statistics (default: the recipe's, 0.3)",
        FRACTION,
    )
    label_balance: float | None = _recipe_s(
        "strength of the |steering| balance of the batches, 0 (none) to 1 (uniform "
        "over bins), in every round (default: the recipe's)",
        FRACTION,
    )
    random_look_frac: float | None = _recipe_s(
        "share of the training route variants drawn with a random look over the "
        "whole route schema (default: the recipe's)",
        FRACTION,
    )
    road_pose_weight: float | None = _recipe_s(
        "weight of an auxiliary training target, the drone's lateral offset (in "
        "half widths) and heading error on the road, read from the same features as "
        "steering; in every round (default: the recipe's, 0: none)",
        Number(lo=0.0, hi=10.0),
    )
    dropout: float | None = _recipe_s(
        "dropout before the steering and collision heads, in every round; it "
        "shrinks the trained heads' outputs towards 0 as a ridge penalty would "
        "(default: the recipe's, DroNet's 0.5)",
        FRACTION,
    )
    appearance_strength: float | None = _recipe_s(
        "width of the training frames' random light, haze, blur and noise, 0 to 1.5 "
        "(default: the recipe's)",
        Number(lo=0.0, hi=1.5),
    )
    teachers: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "a trained weight set whose prediction the targets move towards (knowledge "
            "distillation); repeat for an ensemble, whose mean is used; the same ones again "
            "with --resume",
            flag="--teacher",
            repeat=True,
            type=WEIGHTS,
            to_field=tuple,
        ),
    )
    teacher_weight: float | None = _recipe_s(
        "share of the teachers' mean prediction in the steering and collision "
        "targets, in every round (default: 1 with --teacher, the teachers alone)",
        FRACTION,
    )
    label_near_m: float | None = field(
        default=None,
        metadata=label_near(
            LABEL_OPTIONS_NOTE + "; `a3d model eval` and `a3d model flight-check` score "
            "against the default label unless given the same flags"
        ),
    )
    label_far_m: float | None = field(default=None, metadata=LABEL_FAR)
    resume: bool = field(
        default=False,
        metadata=option("go on from the checkpoints in --out", negatable=False),
    )
    quiet: bool = field(default=False, metadata=option("no progress bar", negatable=False))

    @property
    def preset_name(self) -> str:
        """--preset, or teach for a fine-tune of --from-weights on --data, else shipped."""
        if self.preset is not None:
            return self.preset
        return "teach" if self.data and self.from_weights is not None else "shipped"

    @property
    def start_weights(self) -> Path | None:
        """--from-weights, or with --data and --preset teach its parent (the shipped
        weights)."""
        if self.from_weights is None and self.data and self.preset_name == "teach":
            from train.nav.recipe import PRESETS

            return PRESETS["teach"].parent
        return self.from_weights

    @property
    def fine_tunes(self) -> bool:
        """--from-weights (or teach's parent) fine-tuned on the frames of --data."""
        return bool(self.data) and self.start_weights is not None

    @property
    def training_seed(self) -> int:
        """--seed, or the recipe's."""
        from train.nav.recipe import PRESETS

        return PRESETS[self.preset_name].seed if self.seed is None else self.seed

    def check(self) -> None:
        """The combinations that cannot train, before anything is rendered."""
        if self.replay_frac is not None and not self.fine_tunes:
            raise ConfigError(
                "--replay-frac mixes replay into a fine-tune: give --from-weights and --data"
            )
        if self.data and labels_given(self):
            raise ConfigError(
                "--data holds its labels; --label-near-m/--label-far-m label rendered frames"
            )
        if self.data and self.teachers:
            raise ConfigError("--teacher distils into the rendered recipe, not --data")
        if self.data and self.init_trunk is not None:
            raise ConfigError("--init-trunk starts the rendered recipe's round 0, not --data")
        if not self.data:
            self.recipe().check_start(self.from_weights)
            if self.resume:
                check_resumable(self.out)

    def train_config(self) -> NavTrainConfig:
        """Round 0's training configuration of the chosen recipe, with the overrides."""
        from train.nav.recipe import PRESETS

        cfg = replace(
            PRESETS[self.preset_name].first, threads=self.threads, seed=self.training_seed
        )
        for name in (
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
            value = getattr(self, name)
            if value is not None:
                cfg = replace(cfg, **{name: value})
        return cfg

    def finetune_config(self) -> NavTrainConfig:
        """The preset's fine-tuning configuration with the overrides (the epochs of
        --epochs or --finetune-epochs, the learning rate of --finetune-lr)."""
        from train.nav.recipe import PRESETS

        cfg = replace(
            PRESETS[self.preset_name].finetune, threads=self.threads, seed=self.training_seed
        )
        overrides: tuple[tuple[str, Any], ...] = (
            ("epochs", self.epochs),
            ("epochs", self.finetune_epochs),
            ("lr", self.finetune_lr),
            ("steps_per_epoch", self.steps_per_epoch),
            ("batch_size", self.batch_size),
            ("label_balance", self.label_balance),
            ("road_pose_weight", self.road_pose_weight),
            ("dropout", self.dropout),
        )
        for name, given in overrides:
            if given is not None:
                cfg = replace(cfg, **{name: given})
        return cfg

    def recipe(self) -> Recipe:
        """The chosen recipe with the overrides: round 0's, --rounds, the DAgger rounds'
        learning rate, epochs and visited share, and the balance, the road-pose weight
        and the training frames' looks, which hold for every round."""
        from train.nav.recipe import PRESETS

        recipe = replace(PRESETS[self.preset_name], first=self.train_config())
        finetune_overrides: tuple[tuple[str, Any], ...] = (
            ("label_balance", self.label_balance),
            ("road_pose_weight", self.road_pose_weight),
            ("dropout", self.dropout),
            ("trunk_lr_scale", self.trunk_lr_scale),
            ("lr", self.finetune_lr),
            ("epochs", self.finetune_epochs),
        )
        for name, given in finetune_overrides:
            if given is not None:
                recipe = replace(recipe, finetune=replace(recipe.finetune, **{name: given}))
        if self.visited_frac is not None:
            recipe = replace(recipe, visited_frac=self.visited_frac)
        for name in ("random_look_frac", "appearance_strength"):
            if getattr(self, name) is not None:
                sample = replace(recipe.sample, **{name: getattr(self, name)})
                recipe = replace(recipe, sample=sample)
        weight = self.teacher_weight
        if weight is not None and not self.teachers:
            raise ConfigError("--teacher-weight needs at least one --teacher")
        if self.teachers:
            share = 1.0 if weight is None else weight
            if share <= 0:
                raise ConfigError("--teacher-weight must be above 0 with --teacher")
            recipe = replace(
                recipe,
                teachers=self.teachers,
                first=replace(recipe.first, teacher_weight=share),
                finetune=replace(recipe.finetune, teacher_weight=share),
            )
        recipe = replace(recipe, labels=label_config(self, recipe.labels))
        if self.init_trunk is not None:
            # round 0 is trained from the trunk, so the recipe's parent (v2) is not copied in
            recipe = replace(recipe, trunk_from=trunk_source(self.init_trunk), parent=None)
        if self.rounds is not None:
            if self.rounds < 0:
                raise ConfigError(f"--rounds must be >= 0, got {self.rounds}")
            recipe = replace(recipe, rounds=self.rounds)
        return recipe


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


def trunk_source(text: str) -> str:
    """``published`` or a weight set's folder (checked now, before any work)."""
    from a3d.nav.artifacts import load_weight_set
    from train.nav.dronet_import import PUBLISHED

    if text == PUBLISHED:
        return text
    load_weight_set(text).verify()
    return text
