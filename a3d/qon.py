"""Quality of Navigation, the paper's Eq. (2). Pure functions.

QoN over a window is the fraction of decisions whose applied steering lies within
``epsilon`` radians of the ground truth: the 448 px, JPEG-95, zero-latency prediction for
the scene at the moment the decision was applied.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError
from a3d.timing import TAU_S

EPSILON_RAD = 0.13  # the paper's simulation setting (Sec. VIII-A)
WINDOW_S = TAU_S  # one scheduler step


def _as_finite(name: str, values: Sequence[float] | npt.ArrayLike) -> npt.NDArray[np.float64]:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name}[{i}] is {arr[i]}: QoN needs finite steering angles")
    return arr


def successes(
    predicted_rad: Sequence[float] | npt.ArrayLike,
    truth_rad: Sequence[float] | npt.ArrayLike,
    epsilon_rad: float = EPSILON_RAD,
) -> npt.NDArray[np.bool_]:
    """Per decision: does it meet the service objective |pred - truth| <= epsilon (Eq. 1)?"""
    if not (epsilon_rad >= 0 and math.isfinite(epsilon_rad)):
        raise InputError(f"epsilon must be a finite angle >= 0, got {epsilon_rad}")
    pred = _as_finite("predicted_rad", predicted_rad)
    truth = _as_finite("truth_rad", truth_rad)
    if pred.shape != truth.shape:
        raise InputError(
            f"QoN needs one ground truth per decision: {pred.size} predictions, "
            f"{truth.size} ground truths"
        )
    # The tiny slack keeps a decision exactly on the threshold a success despite rounding.
    ok: npt.NDArray[np.bool_] = np.abs(pred - truth) <= epsilon_rad + 1e-12
    return ok


def qon(
    predicted_rad: Sequence[float] | npt.ArrayLike,
    truth_rad: Sequence[float] | npt.ArrayLike,
    epsilon_rad: float = EPSILON_RAD,
) -> float:
    """QoN of one window, Eq. (2).

    A window without any applied decision has QoN 0: the drone flew it without a single
    successful navigation service (this is what happens when latency exceeds the window).
    """
    ok = successes(predicted_rad, truth_rad, epsilon_rad)
    if ok.size == 0:
        return 0.0
    return float(ok.mean())


def windowed_qon(
    applied_time_s: Sequence[float] | npt.ArrayLike,
    predicted_rad: Sequence[float] | npt.ArrayLike,
    truth_rad: Sequence[float] | npt.ArrayLike,
    start_s: float,
    end_s: float,
    window_s: float = WINDOW_S,
    epsilon_rad: float = EPSILON_RAD,
) -> npt.NDArray[np.float64]:
    """QoN of each window ``[start + k*w, start + (k+1)*w)`` covering ``[start, end)``."""
    if not window_s > 0:
        raise InputError(f"window must be > 0 s, got {window_s}")
    t = _as_finite("applied_time_s", applied_time_s)
    ok = successes(predicted_rad, truth_rad, epsilon_rad)
    if t.shape != ok.shape:
        raise InputError(f"{t.size} apply times for {ok.size} decisions")
    n = max(0, math.ceil((end_s - start_s) / window_s - 1e-9))
    out = np.zeros(n, dtype=np.float64)
    if n == 0:
        return out
    idx = np.floor((t - start_s) / window_s).astype(np.int64)
    inside = (idx >= 0) & (idx < n)
    counts = np.bincount(idx[inside], minlength=n)
    hits = np.bincount(idx[inside], weights=ok[inside].astype(np.float64), minlength=n)
    np.divide(hits, counts, out=out, where=counts > 0)
    return out
