"""How the shipped navigation model is trained (v3): the recipe and its rounds.

1. **Round 0** trains from DroNet's initialisation on frames rendered as training goes
   (:class:`RenderedFrames`) from the generated training routes, half of each round's
   route variants with a random look over the whole route schema
   (:func:`sim.world.looks.random_look`) and every frame with a random appearance wider
   than the test looks (``appearance_strength`` 1.5: light, haze, blur, noise), batches
   label-balanced over |steering| bins (:func:`train.nav.loop.balanced_probabilities`).
2. **DAgger rounds 1..n**: the previous round's weights fly virtual flights on training
   routes (:func:`train.nav.rollouts.fly_rollouts`); the poses they visited, up to where
   they left the road, join the pool of every earlier round, and a share
   (``visited_frac``) of the next frames is rendered there (new looks, geometric labels).
   The round fine-tunes the previous weights on that mix.

Everything lands in ``out/round-K/`` (weight set, curves, checkpoint, visited poses and
the rollouts' outcomes); a finished round is not redone, an interrupted one resumes from
its checkpoint (``resume``), so the whole recipe survives being killed. The last round's
weight set and the curve of all rounds are copied to ``out``. ``from_weights`` skips round
0: the given weight set (by default the recipe's named ``parent``) is copied in as round 0
and the DAgger rounds fine-tune it.
``teachers`` distil trained weight sets into every round's targets (their mean
prediction, ``NavTrainConfig.teacher_weight`` of the way from the labels).

The presets: ``shipped`` is how the shipped weights (v3) were made, one DAgger round
that fine-tunes model v2 on v2's own sampling (its ``parent``, the weight set kept in
``train/nav/weights/v2``); ``scratch`` is the full recipe from DroNet's initialisation
(label-balanced round 0 on random looks, two DAgger rounds), which flew worse
(``experiments/2026-12-17-scratch-recipe-label-balanced.md``); ``short`` is minutes
long, for tests; ``teach`` is the fine-tune of a new road's frames (its parent the shipped
weights, :mod:`train.nav.finetune`); ``dronet-trunk`` starts round 0 from the original
DroNet's real-world trunk (``trunk_from``) and then follows the way v3 was made (v2's
round 0, the shipped DAgger round).
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.nav.artifacts import MANIFEST_NAME, load_model, load_weight_set, write_manifest
from sim.world.camera import DronePose
from sim.world.labels import LabelConfig
from sim.world.route import Route
from train.nav.checkpoint import load_road_pose_head, save_road_pose_head
from train.nav.curves import CURVE_PNG, STEPS_CSV, plot, read_csv, write_csv
from train.nav.data import NavDataset
from train.nav.dataset import SampleConfig, stream_frames
from train.nav.loop import EpochRecord, NavTrainConfig, TrainHistory, TrainState
from train.nav.rollouts import (
    VISITED_NAME,
    RolloutPlan,
    fly_rollouts,
    load_visited,
    rollout_stats,
    save_visited,
)

FRAMES_PER_ROUTE = 300  # per route and round of the rendered training stream
TRAIN_SAMPLE = SampleConfig(random_look_frac=0.5, appearance_strength=1.5)


@dataclass(frozen=True)
class Recipe:
    first: NavTrainConfig  # round 0, from scratch
    finetune: NavTrainConfig  # each DAgger round, from the previous round's weights
    rounds: int  # DAgger rounds after round 0
    rollouts: RolloutPlan = field(default_factory=RolloutPlan)
    visited_frac: float = 0.3  # share of a DAgger round's frames at visited poses
    sample: SampleConfig = TRAIN_SAMPLE
    frames_per_route: int = FRAMES_PER_ROUTE
    seed: int = 0  # the training seed unless one is given
    # The named weight set round 0 is when no ``from_weights`` is given (a recipe that
    # fine-tunes), or None when round 0 trains from scratch.
    parent: Path | None = None
    # Weight sets whose mean prediction every round distils into its targets
    # (NavTrainConfig.teacher_weight of the way); none: the labels alone.
    teachers: tuple[Path, ...] = ()
    # The geometric labels every round trains to (look-ahead points); the validation
    # frames must use the same ones, while `a3d model eval` scores against the default
    # definition unless given the same --label-near-m/--label-far-m.
    labels: LabelConfig = field(default_factory=LabelConfig)
    # The trunk round 0 starts from (train.nav.dronet_import.trunk_state: "published",
    # DroNet's real-world weights, or a weight set's folder); None: DroNet's He init.
    trunk_from: str | None = None

    def start_weights(self, from_weights: Path | None) -> Path | None:
        """The weight set round 0 is: ``from_weights`` if given, else the parent."""
        return from_weights if from_weights is not None else self.parent

    def check_start(self, from_weights: Path | None) -> None:
        """Raise ConfigError if round 0 cannot start this way (before any work is done)."""
        if from_weights is not None and self.trunk_from is not None:
            raise ConfigError(
                "--from-weights skips round 0, which is what starts from --init-trunk: "
                "give one of them"
            )
        if from_weights is None and self.parent is not None:
            if not (self.parent / MANIFEST_NAME).is_file():
                raise ConfigError(
                    f"this recipe fine-tunes model v2, whose weight set {self.parent} is "
                    "missing (restore it from the repository, give another with "
                    "--from-weights, or --preset scratch to train from DroNet's "
                    "initialisation)"
                )
            load_weight_set(self.parent).verify()
        if self.start_weights(from_weights) is not None and self.rounds < 1:
            raise ConfigError("starting from given weights needs at least one DAgger round")
        for teacher in self.teachers:
            load_weight_set(teacher).verify()  # a bad teacher is named before any work


# Steering: plain MSE on label-balanced batches (strength 0.5); collision: DroNet's hard
# mining. Resolutions weighted a little towards 224 px (448 px steps cost ~4x more).
_V3 = NavTrainConfig(
    epochs=20,
    steps_per_epoch=250,
    label_balance=0.5,
    hard_mining=False,
    resolution_weights=(0.25, 0.4, 0.35),
)
_FINETUNE = replace(_V3, epochs=4, lr=3e-4, dronet_epoch_start=100.0)
_ROLLOUTS = RolloutPlan(flights=12, time_limit_s=45.0)
SCRATCH = Recipe(first=_V3, finetune=_FINETUNE, rounds=2, rollouts=_ROLLOUTS)
# Model v2 (shipped 2026-12-13 to 2026-12-22), kept as the named parent of the shipped
# weights: its state dict and the ONNX graphs its rollouts fly, as shipped.
V2_WEIGHTS = Path(__file__).resolve().parent / "weights" / "v2"
# The shipped v3: no label balance (it broke every balanced run's flights), no random
# looks and v2's appearance width (random looks cost coastline), seed 1.
SHIPPED = Recipe(
    first=_V3,
    finetune=replace(_FINETUNE, label_balance=0.0),
    rounds=1,
    rollouts=_ROLLOUTS,
    sample=SampleConfig(random_look_frac=0.0, appearance_strength=1.0),
    seed=1,
    parent=V2_WEIGHTS,
)
# Minutes, for tests: a few steps of a few frames, one DAgger round of one short flight.
_TINY = NavTrainConfig(
    epochs=1,
    steps_per_epoch=3,
    batch_size=8,
    pool_size=16,
    pool_refresh=2,
    val_samples=8,
    threads=1,
    label_balance=0.5,
)
SHORT = Recipe(
    first=_TINY,
    finetune=replace(_TINY, steps_per_epoch=2, dronet_epoch_start=100.0),
    rounds=1,
    rollouts=RolloutPlan(flights=1, latencies_s=(0.2,), time_limit_s=3.0),
    frames_per_route=8,
)
SHIPPED_WEIGHTS = Path(__file__).resolve().parents[2] / "a3d" / "nav" / "weights"
# Teaching a new road (`a3d model train --from-weights W --data DIR...`, train.nav.finetune):
# the shipped DAgger round's fine-tune (lr 3e-4, no label balance, the collision loss at
# full weight) as 10 epochs of 100 steps, the measured run (6 min on 2 cores); its
# replay share is rendered on the shipped recipe's routes with its sampling (seed 1).
TEACH = replace(
    SHIPPED,
    finetune=replace(SHIPPED.finetune, epochs=10, steps_per_epoch=100),
    parent=SHIPPED_WEIGHTS,
)
# The paper's way (issue 30): the trunk (10 convolutions, 6 batch norms) from DroNet's
# published real-world weights, new heads after the SPP, then the project's recipe:
# round 0 as model v2 was trained (NavTrainConfig's defaults, v2's sampling) and the shipped
# DAgger round.
DRONET_TRUNK = replace(SHIPPED, first=NavTrainConfig(), parent=None, trunk_from="published")
PRESETS = {
    "shipped": SHIPPED,
    "scratch": SCRATCH,
    "short": SHORT,
    "teach": TEACH,
    "dronet-trunk": DRONET_TRUNK,
}


class RenderedFrames:
    """A :class:`~train.nav.stream.FrameSource`: the world's endless frame stream
    (:func:`train.nav.dataset.stream_frames`), resumable after ``skip`` frames."""

    def __init__(
        self,
        routes: Sequence[Route],
        seed: int,
        frames_per_route: int = FRAMES_PER_ROUTE,
        config: SampleConfig | None = None,
        visited: dict[str, list[DronePose]] | None = None,
        skip: int = 0,
        labels: LabelConfig | None = None,
    ) -> None:
        self._frames = stream_frames(
            routes,
            seed,
            frames_per_route,
            config or SampleConfig(),
            labels=labels,
            visited=visited,
            skip=skip,
        )
        poses = sum(len(v) for v in (visited or {}).values())
        self._desc = (
            f"frames rendered on the fly from {len(routes)} routes "
            f"({frames_per_route} per route and round, seed {seed}"
            + (f", {poses} visited poses" if poses else "")
            + ")"
        )

    def take(self, n: int) -> NavDataset:
        return frames_to_dataset(list(itertools.islice(self._frames, n)), self._desc)

    def describe(self) -> str:
        return self._desc


def frames_to_dataset(frames: list[Any], where: str) -> NavDataset:
    import numpy as np

    from train.nav.data import check_arrays

    return check_arrays(
        np.stack([f.image for f in frames]),
        np.array([f.labels.steering_rad for f in frames], np.float32),
        np.array([f.labels.collision for f in frames], np.uint8),
        where,
        np.array(
            [[f.labels.lateral_offset_frac, f.labels.heading_error_rad] for f in frames],
            np.float32,
        ),
    )


def _round_config(recipe: Recipe, k: int, threads: int, seed: int) -> NavTrainConfig:
    base = recipe.first if k == 0 else recipe.finetune
    return replace(base, threads=threads, seed=seed + k)


def train_round(
    recipe: Recipe,
    k: int,
    out: Path,
    routes: Sequence[Route],
    val: NavDataset | None,
    visited: dict[str, list[DronePose]],
    *,
    seed: int,
    threads: int,
    resume: bool,
    log: Callable[[str], None],
    quiet: bool,
) -> dict[str, Any]:
    """Round ``k``'s training into ``out`` (resumed from its checkpoint if asked)."""
    from train.nav.checkpoint import CHECKPOINT_NAME, load_checkpoint
    from train.nav.pipeline import train_and_export

    cfg = _round_config(recipe, k, threads, seed)
    state: TrainState | None = None
    teachers = [teacher_record(t)["state_sha256"] for t in recipe.teachers]
    labels = asdict(recipe.labels)
    extra: dict[str, Any] = {"teachers": teachers, "labels": labels}
    if resume and (out / CHECKPOINT_NAME).is_file():
        state, extra = load_checkpoint(out)
        if extra.get("teachers", []) != teachers:
            raise ConfigError(
                f"{out / CHECKPOINT_NAME} was trained with {len(extra.get('teachers', []))} "
                f"teacher(s) other than the {len(teachers)} given: resume with the same "
                "--teacher weight sets"
            )
        # A checkpoint from before the labels were recorded trained to the default ones.
        if extra.get("labels", asdict(LabelConfig())) != labels:
            raise ConfigError(
                f"{out / CHECKPOINT_NAME} was trained to other labels ({extra.get('labels')}) "
                f"than the ones given ({labels}): resume with the same --label-near-m and "
                "--label-far-m"
            )
    sample = replace(recipe.sample, visited_frac=recipe.visited_frac if visited else 0.0)
    source = RenderedFrames(
        routes,
        seed + k,
        recipe.frames_per_route,
        sample,
        visited,
        skip=state.pool_frames_seen if state is not None else 0,
        labels=recipe.labels,
    )
    init = init_head = None
    if k == 0 and state is None and recipe.trunk_from is not None:
        from train.nav.dronet_import import trunk_state

        log(f"round 0: the trunk from {recipe.trunk_from}, new heads")
        init = trunk_state(recipe.trunk_from)
    if k > 0 and state is None:
        previous = out.parent / f"round-{k - 1}"
        init = load_model(previous).state_dict()
        if cfg.road_pose_weight > 0:
            init_head = load_road_pose_head(previous)
            if init_head is None:
                log(
                    f"round {k}: no road-pose head was trained with {previous}'s weights; "
                    "a new one starts from random weights"
                )
    return train_and_export(
        cfg,
        source,
        val,
        out,
        log,
        resume=state,
        init_state=init,
        init_road_pose_head=init_head,
        checkpoint_extra=extra,
        quiet=quiet,
        teachers=[load_model(t) for t in recipe.teachers],
    )


def run_recipe(
    recipe: Recipe,
    out: Path,
    routes: Sequence[Route],
    val: NavDataset | None,
    *,
    seed: int = 0,
    threads: int = 2,
    resume: bool = False,
    log: Callable[[str], None] = print,
    quiet: bool = False,
    from_weights: Path | None = None,
) -> dict[str, Any]:
    """All rounds of ``recipe`` into ``out/round-K``; the last one's weight set and the
    curve of all rounds into ``out``. Returns the final manifest's info."""
    t0 = time.monotonic()
    recipe.check_start(from_weights)
    from_weights = recipe.start_weights(from_weights)
    if from_weights is not None and not (out / "round-0" / MANIFEST_NAME).is_file():
        log(f"round 0: the weight set {from_weights}, copied")
        copy_weight_set(from_weights, out / "round-0")
    rounds_info: list[dict[str, Any]] = []
    for k in range(recipe.rounds + 1):
        rdir = out / f"round-{k}"
        if k > 0 and not (rdir / VISITED_NAME).is_file():
            plan = replace(recipe.rollouts, seed=seed * 1000 + k)
            log(f"round {k}: {plan.flights} rollouts of round {k - 1}'s weights")
            poses, flights = fly_rollouts(
                out / f"round-{k - 1}",
                routes,
                plan,
                rdir / "flights",
                on_flight=lambda r: log(
                    f"  {r.route} at {r.latency_s:g} s, {r.v_max_m_s:g} m/s: "
                    f"{r.distance_m:.0f} m, {r.end_reason}"
                ),
            )
            save_visited(rdir, poses, flights)
        visited = load_visited([out / f"round-{j}" / VISITED_NAME for j in range(1, k + 1)])
        if (rdir / MANIFEST_NAME).is_file():
            log(f"round {k}: done before, kept")
        else:
            log(
                f"round {k}: training"
                + (f" with {sum(map(len, visited.values()))} visited poses" if visited else "")
            )
            train_round(
                recipe, k, rdir, routes, val, visited,
                seed=seed, threads=threads, resume=resume, log=log, quiet=quiet,
            )  # fmt: skip
        info = load_weight_set(rdir).manifest.get("info", {})
        entry = {
            "round": k,
            "train_minutes": info.get("train_minutes"),
            "train_cpu_minutes": info.get("train_cpu_minutes"),
            "final_val": info.get("final_val"),
        }
        flights_file = rdir / "rollouts.json"
        if flights_file.is_file():
            from train.nav.rollouts import Rollout

            flights = [Rollout(**f) for f in json.loads(flights_file.read_text("utf-8"))]
            entry["rollouts"] = rollout_stats(flights)
        rounds_info.append(entry)
    return _finish(recipe, out, rounds_info, time.monotonic() - t0)


def _finish(
    recipe: Recipe, out: Path, rounds_info: list[dict[str, Any]], wall_s: float
) -> dict[str, Any]:
    from train.nav.export import export_weight_set

    last = out / f"round-{recipe.rounds}"
    ws = load_weight_set(last)
    info = dict(ws.manifest.get("info", {}))
    info["recipe"] = {
        "rounds": rounds_info,
        "first": asdict(recipe.first),
        "finetune": asdict(recipe.finetune),
        "rollouts": asdict(recipe.rollouts),
        "visited_frac": recipe.visited_frac,
        "sample": asdict(recipe.sample),
        "frames_per_route": recipe.frames_per_route,
        "teachers": [teacher_record(t) for t in recipe.teachers],
        "labels": asdict(recipe.labels),
        "trunk_from": recipe.trunk_from,
    }
    info["train_minutes"] = round(sum(r["train_minutes"] or 0 for r in rounds_info), 2)
    info["train_cpu_minutes"] = round(sum(r["train_cpu_minutes"] or 0 for r in rounds_info), 2)
    info["recipe_wall_minutes_this_session"] = round(wall_s / 60, 2)
    export_weight_set(load_model(last), out, trained=True, info=info)
    save_road_pose_head(load_road_pose_head(last), out)
    # A round 0 copied from given weights has no curves of its own.
    trained_here = [out / f"round-{k}" for k in range(recipe.rounds + 1)]
    with_curves = [d for d in trained_here if (d / STEPS_CSV).is_file()]
    history = combined_history(with_curves)
    write_csv(history, out)
    title = "round 0 and DAgger rounds" if trained_here[0] in with_curves else (
        f"DAgger round{'s' if recipe.rounds > 1 else ''} from given weights"
    )  # fmt: skip
    plot(history, out / CURVE_PNG, title=f"DroNet-SPP: {title}")
    return info


def teacher_record(folder: Path) -> dict[str, str]:
    """Which weight set taught a model: its folder and its state dict's SHA-256."""
    from a3d.nav.artifacts import STATE_DICT_NAME

    files = load_weight_set(folder).manifest["files"]
    return {"path": str(folder), "state_sha256": files[STATE_DICT_NAME]["sha256"]}


def copy_weight_set(src: Path, dst: Path) -> None:
    """``src``'s weight set copied file by file into ``dst`` after its manifest check,
    with the road-pose head trained with it if there is one; the manifest's info says
    where it came from."""
    ws = load_weight_set(src)
    ws.verify()
    dst.mkdir(parents=True, exist_ok=True)
    for name in ws.manifest["files"]:
        (dst / name).write_bytes((Path(src) / name).read_bytes())
    manifest = dict(ws.manifest)
    manifest["info"] = {**manifest.get("info", {}), "copied_from": str(src)}
    write_manifest(dst, manifest)
    save_road_pose_head(load_road_pose_head(Path(src)), dst)  # the next round goes on with it


def combined_history(round_dirs: Sequence[Path]) -> TrainHistory:
    """The rounds' histories one after the other (steps and epochs renumbered)."""
    out = TrainHistory()
    for d in round_dirs:
        h = read_csv(d)
        s0, e0 = len(out.steps), len(out.epochs)
        out.steps += [replace(s, step=s.step + s0, epoch=s.epoch + e0) for s in h.steps]
        out.epochs += [EpochRecord(e.epoch + e0, e.train_loss, e.val_loss, e.val) for e in h.epochs]
        out.frames_seen += h.frames_seen
    return out
