"""Means with 95% confidence intervals over a cell's flights (Student t). Pure functions.

A closed-loop flight is chaotic: the seed (and even the CPU) decides where a marginal
flight ends, so a study reports the mean of a cell's flights with the Student-t interval
mean +- t(0.975, n-1) * s / sqrt(n), s the sample standard deviation. The t quantile is
computed here (regularised incomplete beta, then bisection) so the study needs no SciPy.

Over several routes the flights are not independent samples: a model flies a route on
every seed or on none, so 100 flights of 10 routes say about as much as 10 routes do.
:func:`bootstrap_mean_ci` resamples the routes (a percentile bootstrap, seeded, so the
same numbers give the same interval) for the share of routes' flights completed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from a3d.errors import InputError

CONFIDENCE = 0.95


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b), for a, b > 0 and x in [0, 1]."""
    if not (a > 0 and b > 0 and 0.0 <= x <= 1.0):
        raise InputError(f"betainc needs a, b > 0 and 0 <= x <= 1, got {a}, {b}, {x}")
    if x in (0.0, 1.0):
        return x
    ln_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    front = math.exp(ln_front)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` degrees of freedom."""
    if not df > 0:
        raise InputError(f"Student t needs df > 0, got {df}")
    tail = 0.5 * betainc(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_ppf(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t with ``df`` degrees of freedom (0 < p < 1)."""
    if not 0.0 < p < 1.0:
        raise InputError(f"a quantile needs 0 < p < 1, got {p}")
    if p < 0.5:
        return -t_ppf(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        lo, hi = hi, hi * 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class MeanCI:
    """Mean and two-sided interval of the finite samples; NaN where undefined."""

    n: int
    mean: float
    lo: float
    hi: float


def mean_ci(samples: Iterable[float], confidence: float = CONFIDENCE) -> MeanCI:
    """Mean and Student-t interval of the finite values (NaN and inf are left out).

    No sample: everything NaN. One sample: the mean, and a NaN interval (one flight says
    nothing about the spread). All samples equal: an interval of zero width.
    """
    xs = [float(x) for x in samples if math.isfinite(x)]
    n = len(xs)
    if n == 0:
        return MeanCI(0, math.nan, math.nan, math.nan)
    m = math.fsum(xs) / n
    if n == 1:
        return MeanCI(1, m, math.nan, math.nan)
    s = math.sqrt(math.fsum((x - m) ** 2 for x in xs) / (n - 1))
    half = t_ppf(0.5 + confidence / 2.0, n - 1) * s / math.sqrt(n)
    return MeanCI(n, m, m - half, m + half)


BOOTSTRAP_RESAMPLES = 10_000


def bootstrap_mean_ci(
    samples: Iterable[float],
    confidence: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
) -> MeanCI:
    """Mean and percentile-bootstrap interval of the finite values (one value per
    independent unit, e.g. a route's completed share). Fewer than two: a NaN interval."""
    xs = np.array([float(x) for x in samples if math.isfinite(x)], dtype=np.float64)
    n = len(xs)
    if n == 0:
        return MeanCI(0, math.nan, math.nan, math.nan)
    m = float(xs.mean())
    if n == 1:
        return MeanCI(1, m, math.nan, math.nan)
    if resamples < 1:
        raise InputError(f"a bootstrap needs resamples >= 1, got {resamples}")
    draws = np.random.default_rng(seed).integers(0, n, size=(resamples, n))
    means = xs[draws].mean(axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return MeanCI(n, m, float(lo), float(hi))
