"""Re-estimating a trained model's statistics on frozen features (no gradient steps).

Two things a training run leaves that are not a function of its weights alone:

* **BatchNorm running statistics** are an exponential average (momentum 0.1) over the
  last ten or so batches, each at one random resolution, so the eval-mode model depends
  on the last batches' draws. :func:`recalibrate_batchnorm` replaces them by the plain
  mean and variance over given batches ("precise BN", Wu & Johnson 2021).
* **The steering head** was trained through dropout (DroNet's 0.5 before the heads).
  For a linear head, inverted dropout with rate ``p`` adds ``p / (1 - p) * sum_i w_i^2
  x_i^2`` to the expected squared error: a ridge penalty that shrinks the output
  towards 0, i.e. under-steer in bends. :func:`ridge_head` is the least-squares head on
  the eval-mode features with a small, explicit ridge instead.

Both take arrays or batches as arguments; rendering the frames is the caller's job.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from a3d.nav.model import DroNetSPP

F64 = npt.NDArray[np.float64]


def recalibrate_batchnorm(model: DroNetSPP, batches: Iterable[torch.Tensor]) -> DroNetSPP:
    """A copy of ``model`` (eval mode) whose BatchNorm layers hold the mean and variance
    of their inputs over ``batches`` (each ``[B, 1, r, r]`` in [0, 1]), every batch
    weighted alike; the weights are untouched."""
    out = copy.deepcopy(model)
    norms = [m for m in out.modules() if isinstance(m, nn.BatchNorm2d)]
    for bn in norms:
        bn.reset_running_stats()
        bn.momentum = None  # a cumulative average: every batch counts the same
    out.train()
    seen = 0
    with torch.no_grad():
        for x in batches:
            out.features(x)
            seen += 1
    if seen == 0:
        raise ValueError("no batches to estimate the BatchNorm statistics from")
    originals = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    for bn, original in zip(norms, originals, strict=True):
        bn.momentum = original.momentum
    return out.eval()


@dataclass(frozen=True)
class LinearHead:
    weight: F64  # [features]
    bias: float


def ridge_head(features: npt.ArrayLike, targets: npt.ArrayLike, ridge: float) -> LinearHead:
    """The head minimising ``mean((f . w + b - y)^2) + ridge * |w|^2`` (``b`` not
    penalised), in closed form on centred features."""
    f = np.asarray(features, dtype=np.float64)
    y = np.asarray(targets, dtype=np.float64)
    if f.ndim != 2 or y.shape != (len(f),):
        raise ValueError(f"features [N, F] and targets [N] expected, not {f.shape}, {y.shape}")
    if len(f) < 2:
        raise ValueError("at least two samples are needed to fit a head")
    if ridge < 0:
        raise ValueError(f"ridge must be >= 0, got {ridge}")
    mu, ym = f.mean(axis=0), float(y.mean())
    fc = f - mu
    gram = fc.T @ fc / len(f) + ridge * np.eye(f.shape[1])
    # lstsq, not solve: at ridge 0 the features of a ReLU network are rank deficient.
    w = np.linalg.lstsq(gram, fc.T @ (y - ym) / len(f), rcond=None)[0]
    return LinearHead(w, ym - float(mu @ w))


def with_steering_head(model: DroNetSPP, head: LinearHead) -> DroNetSPP:
    """A copy of ``model`` (eval mode) that steers with ``head``."""
    out = copy.deepcopy(model).eval()
    weight = torch.from_numpy(head.weight.astype(np.float32))
    if weight.shape != out.steering.weight.shape[1:]:
        raise ValueError(
            f"a head of {weight.shape[0]} features for a model of {out.steering.in_features}"
        )
    with torch.no_grad():
        out.steering.weight.copy_(weight[None])
        out.steering.bias.fill_(head.bias)
    return out


def spp_features(model: DroNetSPP, x: npt.NDArray[np.float32], batch_size: int = 64) -> F64:
    """The eval-mode SPP features (what the heads read) of ``x`` ``[N, 1, r, r]``."""
    model.eval()
    with torch.no_grad():
        parts = [
            model.features(torch.from_numpy(x[i : i + batch_size])).numpy()
            for i in range(0, len(x), batch_size)
        ]
    return np.concatenate(parts).astype(np.float64)
