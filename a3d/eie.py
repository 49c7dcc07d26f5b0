"""Environmental Information Encoding: complexity (Eq. 3) and dynamics (Eq. 4). Pure.

Complexity c measures how much the model's output depends on the input resolution
(measured at idle times on one frame at 448 and 112 px); dynamics d measures how fast
the scene changes, from the spread of the decisions in the latest window.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from a3d.errors import InputError

ALPHA = 0.3  # Eq. (3): brings the collision term to the steering term's magnitude
BETA = 0.09  # Eq. (4)


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise InputError(f"{name} is {value}: EIE needs finite model outputs")
    return float(value)


def complexity(
    steering_high_rad: float,
    steering_low_rad: float,
    collision_high: float,
    collision_low: float,
    alpha: float = ALPHA,
) -> float:
    """c = |theta_high - theta_low| + alpha |p_high - p_low| (Eq. 3)."""
    th = _finite("steering_high_rad", steering_high_rad)
    tl = _finite("steering_low_rad", steering_low_rad)
    ph = _finite("collision_high", collision_high)
    pl = _finite("collision_low", collision_low)
    return abs(th - tl) + alpha * abs(ph - pl)


def dynamics(
    steering_rad: Sequence[float], collision_prob: Sequence[float], beta: float = BETA
) -> float:
    """d = sigma(theta) + beta sigma(p) over one window's decisions (Eq. 4).

    Population standard deviation; NaN for an empty window (nothing to measure yet).
    """
    theta = np.asarray(steering_rad, dtype=np.float64).reshape(-1)
    p = np.asarray(collision_prob, dtype=np.float64).reshape(-1)
    if theta.shape != p.shape:
        raise InputError(f"{theta.size} steering angles but {p.size} collision probabilities")
    if theta.size == 0:
        return math.nan
    if not (np.isfinite(theta).all() and np.isfinite(p).all()):
        raise InputError("a decision in the window is NaN or infinite: EIE needs finite outputs")
    return float(theta.std() + beta * p.std())
