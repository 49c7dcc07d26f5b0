"""How much any causal scheduler could gain over the best fixed action: a learnability check.

The oracle's gap to the best fixed action (3-4.5 QoN points here) is a hindsight gap: it
picks each window's best action after the fact. Only the part of it that the drone's
state predicts can be learned. This module measures that part on labelled windows
(:class:`train.scheduler.oracle_labels.WindowLabels`, every window flown under all 12 actions):

* rows are grouped by the edge cores they had (``c / spread`` to ``c * spread``);
* within a group, the state is cut into quantile bins of a few encoded features
  (:data:`FEATURES`), and a *bin policy* takes, in each bin, the action with the highest
  mean QoN: the best any policy can do that sees only those features at that coarseness;
* its gain over the group's best fixed action is measured in-sample (optimistic: it also
  fits the noise of each bin) and by repeated two-fold cross-validation: the bin policy
  and the best fixed action both chosen on one half and both scored on the other (the
  honest estimate).

If the cross-validated gain is not above zero for any feature set, the state does not
predict which action wins a window: no policy trained on it will beat the best fixed
action, however it is trained, and the oracle's gap is luck (docs/scheduler.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError
from a3d.scheduler.observation import FEATURE_NAMES
from train.scheduler.oracle_labels import WindowLabels

# Encoded features by name (EIE encoding); grouping is by edge cores, so no bin uses them.
FEATURES: dict[str, int] = {n: i for i, n in enumerate(FEATURE_NAMES) if n != "edge_cores"}
DEFAULT_FEATURE_SETS: tuple[tuple[str, ...], ...] = (
    ("bandwidth",),
    ("bandwidth", "complexity"),
    ("bandwidth", "bandwidth_prev1", "bandwidth_prev2"),
    ("bandwidth", "complexity", "dynamics"),
    ("bandwidth", "link_age", "last_location"),
)


@dataclass(frozen=True)
class Headroom:
    edge_cores: float
    features: tuple[str, ...]
    bins_per_feature: int
    rows: int
    best_fixed_action: int
    best_fixed_qon: float
    oracle_gain: float  # the hindsight oracle's mean QoN minus the best fixed action's
    in_sample_gain: float  # the bin policy fitted and scored on all rows (optimistic)
    cv_gain: float  # mean over the repeats of the held-out half's gain
    cv_gain_sd: float  # the spread of that over the repeats


def check_features(features: Sequence[str]) -> None:
    unknown = [f for f in features if f not in FEATURES]
    if unknown:
        raise InputError(f"unknown feature {unknown[0]!r}; known: {', '.join(FEATURES)}")


def quantile_bins(values: npt.NDArray[np.float32], bins: int) -> npt.NDArray[np.int64]:
    """Each value's quantile bin, 0..bins-1 (ties share a bin, so there may be fewer)."""
    edges = np.unique(np.quantile(values, np.linspace(0.0, 1.0, bins + 1)[1:-1]))
    return np.searchsorted(edges, values, side="left").astype(np.int64)


def bin_keys(
    obs: npt.NDArray[np.float32], columns: Sequence[int], bins: int
) -> npt.NDArray[np.int64]:
    """One integer per row naming its cell of the feature grid."""
    key = np.zeros(obs.shape[0], dtype=np.int64)
    for c in columns:
        key = key * bins + quantile_bins(obs[:, c], bins)
    return key


def bin_policy(key: npt.NDArray[np.int64], qon: npt.NDArray[np.float64]) -> dict[int, int]:
    """Per cell, the action of highest mean QoN over its rows."""
    return {int(k): int(np.argmax(qon[key == k].mean(axis=0))) for k in np.unique(key)}


def score(
    policy: dict[int, int],
    fallback: int,
    key: npt.NDArray[np.int64],
    qon: npt.NDArray[np.float64],
) -> float:
    """Mean QoN of ``policy`` on these rows; a cell it never saw takes ``fallback``."""
    picks = np.array([policy.get(int(k), fallback) for k in key], dtype=np.int64)
    return float(qon[np.arange(qon.shape[0]), picks].mean())


def headroom(
    labels: WindowLabels,
    edge_cores: float,
    features: Sequence[str],
    bins: int = 4,
    spread: float = 1.25,
    repeats: int = 20,
    seed: int = 0,
) -> Headroom:
    """The learnable part of the oracle's gap at ``edge_cores`` (see the module docstring)."""
    check_features(features)
    if bins < 1 or repeats < 1 or spread < 1.0:
        raise InputError("bins and repeats must be >= 1 and spread >= 1")
    if edge_cores > 0:
        m = (labels.cores >= edge_cores / spread) & (labels.cores <= edge_cores * spread)
    else:
        m = labels.cores <= 0.0
    if int(m.sum()) < 4:
        raise InputError(f"only {int(m.sum())} labelled windows near {edge_cores:g} edge cores")
    qon = labels.qon[m].astype(np.float64)
    key = bin_keys(labels.obs_eie[m], [FEATURES[f] for f in features], bins)
    fixed = qon.mean(axis=0)
    best = int(np.argmax(fixed))
    rng = np.random.default_rng([seed, 23])
    gains = []
    for _ in range(repeats):
        fit_rows = np.zeros(qon.shape[0], dtype=bool)
        fit_rows[rng.permutation(qon.shape[0])[: qon.shape[0] // 2]] = True
        test_rows = ~fit_rows
        fallback = int(np.argmax(qon[fit_rows].mean(axis=0)))
        pol = bin_policy(key[fit_rows], qon[fit_rows])
        # both learned from the fit half and scored on the other: does choosing by the
        # state beat the one action that fitted best overall?
        test_q = qon[test_rows]
        gains.append(
            score(pol, fallback, key[test_rows], test_q) - float(test_q[:, fallback].mean())
        )
    full = bin_policy(key, qon)
    return Headroom(
        edge_cores=edge_cores,
        features=tuple(features),
        bins_per_feature=bins,
        rows=int(m.sum()),
        best_fixed_action=best,
        best_fixed_qon=float(fixed[best]),
        oracle_gain=float(qon.max(axis=1).mean() - fixed[best]),
        in_sample_gain=score(full, best, key, qon) - float(fixed[best]),
        cv_gain=float(np.mean(gains)),
        cv_gain_sd=float(np.std(gains)),
    )
