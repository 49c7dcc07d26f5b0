"""DroNet's evaluation metrics: steering RMSE and EVA, collision accuracy and F1."""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError

ArrayLike = npt.ArrayLike
COLLISION_THRESHOLD = 0.5
# Bins of |steering label| (rad) for the RMSE by angle: straight on, corrections,
# bends, sharp bends and recoveries.
ANGLE_BIN_EDGES_RAD: tuple[float, ...] = (0.0, 0.1, 0.2, 0.4, 0.6, 0.9, math.pi)


def _pair(pred: ArrayLike, true: ArrayLike, what: str) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pred, dtype=np.float64).ravel()
    t = np.asarray(true, dtype=np.float64).ravel()
    if p.shape != t.shape:
        raise InputError(f"{what}: {p.size} predictions for {t.size} labels")
    if p.size == 0:
        raise InputError(f"{what}: no samples")
    for name, a in (("predictions", p), ("labels", t)):
        if not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise InputError(f"{what}: {name}[{i}] is {a[i]}")
    return p, t


def rmse(pred: ArrayLike, true: ArrayLike) -> float:
    p, t = _pair(pred, true, "rmse")
    return float(np.sqrt(np.mean((p - t) ** 2)))


def explained_variance(pred: ArrayLike, true: ArrayLike) -> float:
    """DroNet's EVA: ``1 - Var[true - pred] / Var[true]``; NaN when the labels are constant."""
    p, t = _pair(pred, true, "explained_variance")
    var_t = float(np.var(t))
    if var_t == 0.0:
        return math.nan
    return float(1.0 - np.var(t - p) / var_t)


def binary_counts(prob: ArrayLike, label: ArrayLike) -> tuple[int, int, int, int]:
    """(tp, fp, fn, tn) with the prediction ``prob >= 0.5``, as DroNet's evaluation."""
    p, t = _pair(prob, label, "collision")
    if not np.all((t == 0) | (t == 1)):
        raise InputError("collision labels must be 0 or 1")
    yhat = p >= COLLISION_THRESHOLD
    y = t == 1
    return (
        int(np.sum(yhat & y)),
        int(np.sum(yhat & ~y)),
        int(np.sum(~yhat & y)),
        int(np.sum(~yhat & ~y)),
    )


def accuracy(prob: ArrayLike, label: ArrayLike) -> float:
    tp, fp, fn, tn = binary_counts(prob, label)
    return (tp + tn) / (tp + fp + fn + tn)


def f1_score(prob: ArrayLike, label: ArrayLike) -> float:
    """F1 of the positive (collision) class; 0 when there is no true positive (as sklearn)."""
    tp, fp, fn, _ = binary_counts(prob, label)
    return 0.0 if tp == 0 else 2 * tp / (2 * tp + fp + fn)


def angle_bin_names(edges: tuple[float, ...] = ANGLE_BIN_EDGES_RAD) -> list[str]:
    last = edges[-1]  # the open-ended bin, as in rmse_by_angle
    return [f"{a:.1f}-{b:.1f}" if b < last else f">{a:.1f}" for a, b in itertools.pairwise(edges)]


def rmse_by_angle(
    pred: ArrayLike, true: ArrayLike, edges: tuple[float, ...] = ANGLE_BIN_EDGES_RAD
) -> dict[str, tuple[float, float, int]]:
    """Per bin of |label|: (RMSE, mean of pred / label, samples); NaN for an empty bin.

    The mean ratio shows under-steering (below 1) where the RMSE alone does not say
    which way the error goes.
    """
    p, t = _pair(pred, true, "rmse_by_angle")
    a = np.abs(t)
    out: dict[str, tuple[float, float, int]] = {}
    bins = itertools.pairwise(edges)
    for name, (lo, hi) in zip(angle_bin_names(edges), bins, strict=True):
        m = (a >= lo) & (a < hi) if hi < edges[-1] else (a >= lo)
        n = int(m.sum())
        if n == 0:
            out[name] = (math.nan, math.nan, 0)
            continue
        err = float(np.sqrt(np.mean((p[m] - t[m]) ** 2)))
        ratio = float(np.mean(p[m] * np.sign(t[m])) / np.mean(a[m])) if lo > 0 else math.nan
        out[name] = (err, ratio, n)
    return out


@dataclass(frozen=True)
class NavMetrics:
    resolution: int
    jpeg_quality: int  # 0 = raw
    rmse: float
    eva: float
    collision_acc: float
    collision_f1: float
    samples: int
    # |label| bin -> (RMSE, mean pred/label, samples); see rmse_by_angle.
    by_angle: dict[str, tuple[float, float, int]] = field(default_factory=dict, compare=False)

    def as_json(self) -> dict[str, Any]:
        """A JSON-safe dict (NaN becomes null); ``by_angle`` as ``rmse_by_angle``."""

        def clean(v: float) -> float | None:
            return None if math.isnan(v) else v

        out: dict[str, Any] = {
            k: (clean(v) if isinstance(v, float) else v)
            for k, v in asdict(self).items()
            if k != "by_angle"
        }
        if self.by_angle:
            out["rmse_by_angle"] = {
                k: {"rmse": clean(e), "ratio": clean(r), "samples": n}
                for k, (e, r, n) in self.by_angle.items()
            }
            out["ratio_by_label_bin"] = [
                {"lo_rad": lo, "hi_rad": hi, "ratio": clean(r), "n": n}
                for lo, hi, r, n in self.ratio_by_label_bin()
            ]
        return out

    def ratio_by_label_bin(self) -> list[tuple[float, float, float, int]]:
        """(lo, hi, mean prediction / label, samples) per bin of |label| (rad); the ratio
        is NaN for the bin that starts at 0 and for empty bins."""
        bins = itertools.pairwise(ANGLE_BIN_EDGES_RAD)
        return [
            (lo, hi, r, n) for (lo, hi), (_, r, n) in zip(bins, self.by_angle.values(), strict=True)
        ]


def nav_metrics(
    resolution: int,
    jpeg_quality: int,
    steer_pred: ArrayLike,
    steer_true: ArrayLike,
    coll_prob: ArrayLike,
    coll_true: ArrayLike,
    steering_known: ArrayLike | None = None,
    collision_known: ArrayLike | None = None,
) -> NavMetrics:
    """The metrics of one cell; ``steering_known`` / ``collision_known`` (0/1 per
    sample, None: all) restrict each head's metrics to the samples that have its label
    (a DroNet collision experiment has no steering, a flight log often no collision
    label); a head with no labelled sample scores NaN."""
    sp, st = np.asarray(steer_pred, np.float64), np.asarray(steer_true, np.float64)
    cp, ct = np.asarray(coll_prob, np.float64), np.asarray(coll_true, np.float64)
    if steering_known is not None:
        keep = np.asarray(steering_known).astype(bool)
        sp, st = sp[keep], st[keep]
    if collision_known is not None:
        keep = np.asarray(collision_known).astype(bool)
        cp, ct = cp[keep], ct[keep]
    has_steer, has_coll = st.size > 0, ct.size > 0
    return NavMetrics(
        resolution=resolution,
        jpeg_quality=jpeg_quality,
        rmse=rmse(sp, st) if has_steer else math.nan,
        eva=explained_variance(sp, st) if has_steer else math.nan,
        collision_acc=accuracy(cp, ct) if has_coll else math.nan,
        collision_f1=f1_score(cp, ct) if has_coll else math.nan,
        samples=int(np.asarray(steer_true).size),
        by_angle=rmse_by_angle(sp, st) if has_steer else {},
    )
