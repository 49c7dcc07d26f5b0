"""Training the navigation model: DroNet's loss and schedule, multi-resolution batches.

The loss is DroNet's (Loquercio et al. 2018, uzh-rpg ``utils.py``/``log_utils.py``)::

    L = L_mse^hard(k_mse) + beta * L_bce^hard(k_bce) + l2 * sum ||W_block||^2

where a hard-mined loss sums the ``k`` largest per-sample losses of the batch and
divides by ``k``; ``beta = max(0, 1 - exp(-(e - 10) / 10))`` phases the collision loss
in after epoch 10 and ``k = B - (B - k_min) * max(0, 1 - exp(-(e - 30) / 30))`` shrinks
from the batch size towards 10 (steering) and 5 (collision) after epoch 30, with ``e``
DroNet's epoch index out of its 100. A short CPU run maps its progress onto those 100
epochs (``e = 100 * step / total_steps``), so the phases keep their proportions.

Each batch is drawn at one random resolution (448/224/112), downscaled from the
448 px renders with the runtime's interpolation and JPEG-augmented (:mod:`train.nav.data`).

An auxiliary target can shape what the features encode: with ``road_pose_weight`` > 0
a linear head on the same SPP features learns where the drone is on the road (its
lateral offset in half widths and heading error, :data:`train.nav.data.ROAD_POSE_COLUMNS`)
and ``road_pose_weight`` times its MSE joins the loss. The steering label carries that
centring only weakly (about 0.09 rad per metre of offset, a few hundredths of the loss
beside the bends'), so the features need not encode it on a look they were not trained
on; the head is trained only, never exported.

Straights must not drown the bends: with ``label_balance`` > 0 the samples of a batch
are drawn with probabilities ``(1 / frequency of their |steering| bin) ** label_balance``
(capped at ``balance_cap`` times the mean), so at 1 every bin is drawn about equally
often (:func:`balanced_probabilities`). ``hard_mining`` (steering) and
``hard_mining_bce`` (collision) off replace DroNet's k schedule by the plain mean over
the batch.

Seeds disagree off the training looks (each leaves its own steering bias on a look it
never saw, experiments/2026-12-23-training-seed-bias.md), and their mean disagrees less:
with ``teachers`` (trained
models, eval mode) and ``teacher_weight`` > 0 the targets of each batch move that share
of the way from the geometric labels to the teachers' mean prediction on the same
augmented frames (:func:`distilled_targets`), so one DroNet learns what an ensemble
would answer (Hinton et al. 2015, knowledge distillation).

A run can start from a trained trunk (``init_state`` without the heads, e.g. the original
DroNet's, :func:`train.nav.dronet_import.trunk_state`) and train it slower than the new
heads, ``trunk_lr_scale`` times their learning rate; at 0 the trunk is frozen, its batch
norms' statistics too.

No wall clock inside: a run is a fixed number of steps and repeats with its seed. At
the end of every epoch ``on_checkpoint`` gets a :class:`TrainState` (weights, optimiser,
random generators, history, the frame pool); ``train(..., resume=state)`` goes on from
it and gives the same run as if it had not stopped.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from a3d.errors import ConfigError
from a3d.nav.model import SPP_FEATURES, DroNetSPP, PreActResidualBlock
from a3d.nav.preprocess import RESOLUTIONS_PX, to_unit_float
from train.nav.data import (
    ROAD_POSE_COLUMNS,
    AugmentConfig,
    NavDataset,
    downscale,
    jpeg_roundtrip,
    make_batch,
)
from train.nav.metrics import ANGLE_BIN_EDGES_RAD, NavMetrics, nav_metrics
from train.nav.stream import FramePool, FrameSource

DRONET_EPOCHS = 100.0
# Road-pose targets are clipped to these magnitudes: frames off the road (a DAgger
# flight's last poses) would otherwise dominate the auxiliary loss.
ROAD_POSE_CLIP = (1.5, 1.0)  # half widths, rad


def dronet_beta(dronet_epoch: float) -> float:
    """Weight of the collision loss at DroNet epoch ``e`` (0 until epoch 10)."""
    return max(0.0, 1.0 - math.exp(-(dronet_epoch - 10.0) / 10.0))


def dronet_k(dronet_epoch: float, batch_size: int, k_min: int) -> int:
    """Number of samples kept by hard mining at DroNet epoch ``e`` (all until epoch 30)."""
    shrink = max(0.0, 1.0 - math.exp(-(dronet_epoch - 30.0) / 30.0))
    return max(1, round(batch_size - (batch_size - k_min) * shrink))


def _hard_mined(per_sample: Tensor, k: int, mask: Tensor | None) -> Tensor:
    if mask is not None:
        per_sample = per_sample * mask
        n_valid = int(mask.sum().item())
    else:
        n_valid = per_sample.numel()
    if n_valid == 0:
        return per_sample.sum() * 0.0  # keeps the graph; no valid sample, no loss
    top = torch.topk(per_sample, min(k, n_valid)).values
    # DroNet divides by k, not by the number kept, when fewer valid samples exist.
    return top.sum() / k


def hard_mined_mse(pred: Tensor, true: Tensor, k: int, mask: Tensor | None = None) -> Tensor:
    """Mean of the ``k`` largest squared steering errors (DroNet's ``hard_mining_mse``)."""
    return _hard_mined((pred - true) ** 2, k, mask)


def hard_mined_bce(logit: Tensor, label: Tensor, k: int, mask: Tensor | None = None) -> Tensor:
    """Mean of the ``k`` largest collision cross-entropies (``hard_mining_entropy``)."""
    bce = F.binary_cross_entropy_with_logits(logit, label, reduction="none")
    return _hard_mined(bce, k, mask)


@dataclass(frozen=True)
class NavTrainConfig:
    epochs: int = 16
    steps_per_epoch: int = 225
    batch_size: int = 32
    lr: float = 1e-3
    lr_final_fraction: float = 0.05  # cosine decay to this share of lr
    l2: float = 1e-4  # DroNet's kernel_regularizer on the block convolutions
    resolutions_px: tuple[int, ...] = RESOLUTIONS_PX
    resolution_weights: tuple[float, ...] = (1.0, 1.0, 1.0)
    k_mse_min: int = 10
    k_bce_min: int = 5
    # DroNet's k schedules for the steering and the collision loss; False: every sample
    # of the batch counts.
    hard_mining: bool = True
    hard_mining_bce: bool = True
    # DroNet epoch (of its 100) the run's schedule starts at: a fine-tuning round of a
    # trained model starts at 100 (collision loss at full weight, k at its minimum).
    dronet_epoch_start: float = 0.0
    label_balance: float = 0.0  # 0: uniform batches; 1: every |steering| bin alike
    balance_edges_rad: tuple[float, ...] = ANGLE_BIN_EDGES_RAD
    balance_cap: float = 6.0  # no sample drawn more than this times the mean probability
    seed: int = 0
    threads: int = 2
    val_samples: int = 400
    dropout: float = 0.5  # DroNet's, before the heads
    road_pose_weight: float = 0.0  # weight of the auxiliary road-pose MSE; 0: no such head
    # Share of the teachers' mean prediction in the steering and collision targets (0:
    # the labels alone); needs teachers given to train().
    teacher_weight: float = 0.0
    # The trunk's learning rate as a share of the heads' (0: frozen, statistics too).
    trunk_lr_scale: float = 1.0
    # Training on a FrameSource: frames held in memory, and replaced before each batch.
    pool_size: int = 3000
    pool_refresh: int = 5
    augment: AugmentConfig = field(default_factory=AugmentConfig)


@dataclass(frozen=True)
class StepRecord:
    step: int
    epoch: int
    resolution_px: int
    loss: float
    mse: float
    bce: float
    beta: float
    k_mse: int
    k_bce: int
    lr: float
    pose_mse: float = 0.0  # the road-pose head's loss (0 without one), unweighted


@dataclass(frozen=True)
class EpochRecord:
    epoch: int
    train_loss: float
    val_loss: float
    val: tuple[NavMetrics, ...]


@dataclass
class TrainHistory:
    steps: list[StepRecord] = field(default_factory=list)
    epochs: list[EpochRecord] = field(default_factory=list)
    frames_seen: int = 0  # distinct training frames the run drew its batches from


def balanced_probabilities(
    steering_rad: np.ndarray, edges: tuple[float, ...], strength: float, cap: float
) -> np.ndarray:
    """Probabilities of drawing each sample: ``(1 / n_bin) ** strength`` by |steering|
    bin (``edges``; beyond the last edge counts as the last bin), capped at ``cap`` times
    the mean and normalised. ``strength`` 0 gives uniform probabilities."""
    n = len(steering_rad)
    if n == 0:
        raise ValueError("no samples to draw from")
    inner = np.asarray(edges[1:-1], dtype=np.float64)
    bins = np.searchsorted(inner, np.abs(np.asarray(steering_rad, np.float64)), side="right")
    counts = np.bincount(bins, minlength=len(edges) - 1).astype(np.float64)
    w = counts[bins] ** -float(strength)
    w /= w.mean()
    w = np.minimum(w, cap)
    return np.asarray(w / w.sum(), dtype=np.float64)


@dataclass
class TrainState:
    """Everything a run needs to go on after ``step`` steps (see :func:`train`)."""

    step: int
    model: dict[str, Tensor]
    optimizer: dict[str, Any]
    numpy_rng: dict[str, Any]
    torch_rng: Tensor
    history: TrainHistory
    order: np.ndarray  # the permutation a fixed dataset is walked in, and where
    cursor: int
    pool: NavDataset | None = None  # the frame pool's frames (training on a source)
    pool_frames_seen: int = 0  # frames taken from the source so far
    road_pose_head: dict[str, Tensor] | None = None  # the auxiliary head, when trained


def predict(
    model: DroNetSPP, gray: np.ndarray, batch_size: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """Steering and collision probability for uint8 images ``[N, r, r]`` (eager, eval)."""
    model.eval()
    steer, prob = [], []
    with torch.no_grad():
        for i in range(0, len(gray), batch_size):
            x = torch.from_numpy(to_unit_float(gray[i : i + batch_size])[:, None])
            s, p = model(x.contiguous(memory_format=torch.channels_last))
            steer.append(s[:, 0].numpy())
            prob.append(p[:, 0].numpy())
    return np.concatenate(steer), np.concatenate(prob)


def evaluate_dataset(
    model: DroNetSPP, data: NavDataset, resolution_px: int, jpeg_quality: int = 0
) -> NavMetrics:
    gray = np.stack(
        [jpeg_roundtrip(downscale(im, resolution_px), jpeg_quality) for im in data.images]
    )
    steer, prob = predict(model, gray)
    known = (data.steering_known, data.collision_known)
    return nav_metrics(
        resolution_px, jpeg_quality, steer, data.steering_rad, prob, data.collision, *known
    )


def new_road_pose_head() -> nn.Linear:
    """The auxiliary head: the SPP features to :data:`ROAD_POSE_COLUMNS`."""
    return nn.Linear(SPP_FEATURES, len(ROAD_POSE_COLUMNS))


def clip_road_pose(true: Tensor) -> Tensor:
    """Road-pose targets clipped to :data:`ROAD_POSE_CLIP`, as the head is trained on."""
    limit = torch.tensor(ROAD_POSE_CLIP, dtype=true.dtype)
    return torch.maximum(torch.minimum(true, limit), -limit)


def road_pose_loss(pred: Tensor, true: Tensor) -> Tensor:
    """Mean squared error over the batch and both road-pose columns, targets clipped."""
    return ((pred - clip_road_pose(true)) ** 2).mean()


@torch.no_grad()
def distilled_targets(
    teachers: Sequence[nn.Module],
    x: Tensor,
    steering_rad: Tensor,
    collision: Tensor,
    weight: float,
) -> tuple[Tensor, Tensor]:
    """The batch's steering and collision targets ``weight`` of the way from the labels
    to the teachers' mean prediction on the same input ``x`` (collision as a soft label,
    the mean probability)."""
    if not teachers or weight <= 0:
        return steering_rad, collision
    outs = [t(x) for t in teachers]
    steer = torch.stack([o[0][:, 0] for o in outs]).mean(0)
    prob = torch.stack([o[1][:, 0] for o in outs]).mean(0)
    return (
        torch.lerp(steering_rad, steer.to(steering_rad.dtype), weight),
        torch.lerp(collision, prob.to(collision.dtype), weight),
    )


HEAD_PREFIXES = ("steering.", "collision.")


def load_init_state(model: DroNetSPP, state: dict[str, Tensor]) -> None:
    """Trained weights into ``model``: all of them, or a trunk without the heads."""
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # a shape that does not fit
        raise ConfigError(f"initial weights do not fit DroNet-SPP: {exc}") from exc
    if unexpected or any(not k.startswith(HEAD_PREFIXES) for k in missing):
        raise ConfigError(
            f"initial weights do not fit DroNet-SPP: unexpected {unexpected[:3]}, missing "
            f"{[k for k in missing if not k.startswith(HEAD_PREFIXES)][:3]}"
        )


def _l2_penalty(model: DroNetSPP) -> Tensor:
    total = torch.zeros(())
    for block in model.blocks:
        if isinstance(block, PreActResidualBlock):
            total = total + block.conv1.weight.pow(2).sum() + block.conv2.weight.pow(2).sum()
    return total


def _lr(cfg: NavTrainConfig, step: int, total: int) -> float:
    cosine = 0.5 * (1 + math.cos(math.pi * step / total))
    return cfg.lr * (cfg.lr_final_fraction + (1 - cfg.lr_final_fraction) * cosine)


def _dronet_epoch(cfg: NavTrainConfig, step: int, total: int) -> float:
    e0 = cfg.dronet_epoch_start
    return e0 + (DRONET_EPOCHS - e0) * step / total


def train(
    cfg: NavTrainConfig,
    train_data: NavDataset | FrameSource,
    val_data: NavDataset | None = None,
    on_epoch: Callable[[EpochRecord], None] | None = None,
    *,
    on_step: Callable[[StepRecord], None] | None = None,
    on_checkpoint: Callable[[TrainState], None] | None = None,
    resume: TrainState | None = None,
    init_state: dict[str, Tensor] | None = None,
    init_road_pose_head: dict[str, Tensor] | None = None,
    teachers: Sequence[nn.Module] = (),
) -> tuple[DroNetSPP, TrainHistory]:
    """Train; returns the model (eval mode, contiguous) and its history.

    ``train_data`` is a fixed dataset (batches walk through seeded permutations of it)
    or a :class:`~train.nav.stream.FrameSource` (batches come from a
    :class:`~train.nav.stream.FramePool` of ``cfg.pool_size`` frames refreshed by
    ``cfg.pool_refresh`` new ones per step). ``init_state`` starts from trained weights
    instead of DroNet's initialisation (a fine-tuning round), ``init_road_pose_head`` the
    auxiliary head from the one trained with them (a fresh head's first steps would pull
    the trained features towards its random start). ``resume`` goes on from a
    state ``on_checkpoint`` was given; a source must then continue where it stood
    (its first ``state.pool_frames_seen`` frames already taken).
    """
    if (cfg.teacher_weight > 0) != bool(teachers):
        raise ConfigError(
            f"teacher_weight {cfg.teacher_weight} with {len(teachers)} teacher(s): "
            "distillation needs both a weight above 0 and at least one teacher"
        )
    for t in teachers:
        t.eval()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    weights = np.asarray(cfg.resolution_weights, dtype=np.float64)
    weights /= weights.sum()
    model = DroNetSPP(dropout=cfg.dropout).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    if init_state is not None:
        load_init_state(model, init_state)
    head: nn.Linear | None = None
    whole = cfg.trunk_lr_scale == 1.0  # one group, as before the trunk had its own rate
    trunk = [p for n, p in model.named_parameters() if not n.startswith(HEAD_PREFIXES)]
    params = [p for n, p in model.named_parameters() if whole or n.startswith(HEAD_PREFIXES)]
    if cfg.road_pose_weight > 0:
        head = new_road_pose_head()
        if init_road_pose_head is not None:
            head.load_state_dict(init_road_pose_head)
        params += list(head.parameters())
    groups: list[dict[str, Any]] = [{"params": params, "lr_scale": 1.0}]
    if not whole and cfg.trunk_lr_scale > 0:
        groups.append({"params": trunk, "lr_scale": cfg.trunk_lr_scale})
    elif not whole:
        for p in trunk:
            p.requires_grad_(False)
    opt = torch.optim.Adam(groups, lr=cfg.lr)
    total = cfg.epochs * cfg.steps_per_epoch
    history = TrainHistory()
    val = None
    if val_data is not None and len(val_data) > 0:
        keep = rng.permutation(len(val_data))[: cfg.val_samples]
        val = val_data.subset(np.sort(keep))
    pool: FramePool | None = None
    if isinstance(train_data, NavDataset):
        if len(train_data) < cfg.batch_size:
            raise ValueError(
                f"need at least {cfg.batch_size} training samples, got {len(train_data)}"
            )
        data = train_data
        history.frames_seen = len(train_data)
    else:
        if cfg.pool_size < cfg.batch_size:
            raise ValueError(f"pool_size {cfg.pool_size} is below the batch size")
        initial = resume.pool if resume is not None else None
        pool = FramePool(train_data, cfg.pool_size, cfg.pool_refresh, rng, initial=initial)
        data = pool.data
    if head is not None and data.road_pose is None:
        raise ConfigError(
            f"road_pose_weight {cfg.road_pose_weight} needs training frames with a "
            "road pose (their lateral offset and heading error); these have none"
        )
    order = rng.permutation(len(data))
    cursor = 0
    first_epoch = 0
    weigh: Callable[[np.ndarray], np.ndarray] | None = None
    if cfg.label_balance > 0:

        def weigh(steering: np.ndarray) -> np.ndarray:
            edges, strength = cfg.balance_edges_rad, cfg.label_balance
            return balanced_probabilities(steering, edges, strength, cfg.balance_cap)

    if resume is not None:
        model.load_state_dict(resume.model)
        if head is not None:
            if resume.road_pose_head is None:
                raise ConfigError("the checkpoint has no road-pose head to resume with")
            head.load_state_dict(resume.road_pose_head)
        opt.load_state_dict(resume.optimizer)
        rng.bit_generator.state = resume.numpy_rng
        torch.set_rng_state(resume.torch_rng)
        history = resume.history
        order, cursor = resume.order, resume.cursor
        if pool is not None:
            pool.frames_seen = resume.pool_frames_seen
        first_epoch = resume.step // cfg.steps_per_epoch
    for epoch in range(first_epoch, cfg.epochs):
        model.train()
        if cfg.trunk_lr_scale == 0:  # a frozen trunk keeps its batch norms' statistics
            for m in model.modules():
                if isinstance(m, nn.BatchNorm2d):
                    m.eval()
        if head is not None:
            head.train()
        losses = []
        for _ in range(cfg.steps_per_epoch):
            step = len(history.steps)
            if pool is not None:
                index = pool.batch_index(cfg.batch_size, weigh)
            elif weigh is not None:
                p = weigh(data.steering_rad)
                index = rng.choice(len(data), size=cfg.batch_size, replace=False, p=p)
            else:
                if cursor + cfg.batch_size > len(order):
                    order, cursor = rng.permutation(len(data)), 0
                index = order[cursor : cursor + cfg.batch_size]
                cursor += cfg.batch_size
            r = int(rng.choice(cfg.resolutions_px, p=weights))
            batch = make_batch(data, index, r, rng, cfg.augment)
            e = _dronet_epoch(cfg, step, total)
            beta = dronet_beta(e)
            b = cfg.batch_size
            k_mse = dronet_k(e, b, cfg.k_mse_min) if cfg.hard_mining else b
            k_bce = dronet_k(e, b, cfg.k_bce_min) if cfg.hard_mining_bce else b
            lr = _lr(cfg, step, total)
            for group in opt.param_groups:
                group["lr"] = lr * group.get("lr_scale", 1.0)  # a checkpoint from before
            xt = torch.from_numpy(batch.x).contiguous(memory_format=torch.channels_last)
            f = model.dropout(model.features(xt))
            steer, logit = model.heads(f)
            y_steer, y_coll = distilled_targets(
                teachers,
                xt,
                torch.from_numpy(batch.steering_rad),
                torch.from_numpy(batch.collision),
                cfg.teacher_weight,
            )
            # A head's loss counts only the frames that have its label (DroNet's masks).
            l_mse = hard_mined_mse(steer[:, 0], y_steer, k_mse, _mask(batch.steering_known))
            l_bce = hard_mined_bce(logit[:, 0], y_coll, k_bce, _mask(batch.collision_known))
            loss = l_mse + beta * l_bce + cfg.l2 * _l2_penalty(model)
            l_pose = torch.zeros(())
            if head is not None and batch.road_pose is not None:
                l_pose = road_pose_loss(head(f), torch.from_numpy(batch.road_pose))
                loss = loss + cfg.road_pose_weight * l_pose
            opt.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            rec = StepRecord(
                step,
                epoch,
                r,
                loss.item(),
                l_mse.item(),
                l_bce.item(),
                beta,
                k_mse,
                k_bce,
                lr,
                l_pose.item(),
            )
            history.steps.append(rec)
            losses.append(rec.loss)
            if on_step is not None:
                on_step(rec)
        val_metrics: tuple[NavMetrics, ...] = ()
        val_loss = math.nan
        if val is not None:
            results = [_validate(model, val, r) for r in cfg.resolutions_px]
            val_metrics = tuple(m for m, _ in results)
            # DroNet's loss at full weight (beta = 1, k = all), averaged over resolutions.
            val_loss = float(
                np.mean([(0.0 if math.isnan(m.rmse) else m.rmse**2) + bce for m, bce in results])
            )
        record = EpochRecord(epoch, float(np.mean(losses)), val_loss, val_metrics)
        history.epochs.append(record)
        if pool is not None:
            history.frames_seen = pool.frames_seen
        if on_epoch is not None:
            on_epoch(record)
        if on_checkpoint is not None:
            on_checkpoint(
                TrainState(
                    step=len(history.steps),
                    model={k: v.detach().clone() for k, v in model.state_dict().items()},
                    optimizer=opt.state_dict(),
                    numpy_rng=dict(rng.bit_generator.state),
                    torch_rng=torch.get_rng_state(),
                    history=history,
                    order=order,
                    cursor=cursor,
                    pool=pool.data if pool is not None else None,
                    pool_frames_seen=pool.frames_seen if pool is not None else 0,
                    road_pose_head=(
                        None
                        if head is None
                        else {k: v.detach().clone() for k, v in head.state_dict().items()}
                    ),
                )
            )
    model = model.eval().to(memory_format=torch.contiguous_format)
    return model, history


def _mask(known: np.ndarray | None) -> Tensor | None:
    return None if known is None else torch.from_numpy(known)


def _validate(model: DroNetSPP, val: NavDataset, r: int) -> tuple[NavMetrics, float]:
    """Metrics and the collision cross-entropy (0 when no frame has a collision label)."""
    steer, prob = predict(model, np.stack([downscale(im, r) for im in val.images]))
    p = np.clip(prob.astype(np.float64), 1e-7, 1 - 1e-7)
    y = val.collision.astype(np.float64)
    known = np.ones(len(y), bool) if val.collision_known is None else val.collision_known > 0
    ce = -(y * np.log(p) + (1 - y) * np.log(1 - p))
    bce = float(np.mean(ce[known])) if known.any() else 0.0
    m = nav_metrics(
        r, 0, steer, val.steering_rad, prob, val.collision, val.steering_known, val.collision_known
    )
    return m, bce
