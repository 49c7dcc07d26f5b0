"""Edge CPU allocation among drones: the paper's Algorithm 1 (Sec. VI-B) and its baselines.

All functions are pure (arrays in, arrays out): the edge server runs them every tau on
the latest bandwidth reports, the numerical multi-drone simulator runs them in virtual
time.

Algorithm 1 (``network_aware``), given offloading ratios f_i = R(b_i), the edge's cores
lambda and the bounds l <= h:

1. initialisation, Eq. (5): s_i = lambda f_i / sum_j f_j;
2. bounded reallocation: shares above h are set to h (set Psi, surplus S+ of Eq. (6)),
   shares below l are set to l (set Phi, shortage S- of Eq. (7)), the rest form Theta;
3. while S+ - S- < 0, the smallest share of Phi is set to 0 and S- decreases by l;
4. the remaining surplus S+ - S- goes to Theta in proportion to the offloading ratios.

Two points the pseudo-code leaves open, decided here:

* Step 3 drops the k smallest Phi members at once, k being the least count that makes the
  surplus non-negative: the loop's result, found in O(n) (``numpy.partition``) instead of
  one minimum search per iteration. Equal shares are dropped from the highest index
  first, so the drones that registered first keep their service (deterministic ties).
* Step 4, taken literally, can lift a Theta share above h (a large surplus on a few
  drones). ``cap_surplus=True`` (the default) hands the surplus out proportionally but
  never beyond h (water filling, the only O(n log n) step, and only when a cap binds);
  what no drone can take stays idle, as the paper's bound intends: cores beyond h give
  little (its Fig. 12 left). ``cap_surplus=False`` is the literal pseudo-code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from groundstation.defaults import (
    DEFAULT_LOWER_BOUND_CORES,
    DEFAULT_STEP_CORES,
    DEFAULT_UPPER_BOUND_CORES,
)
from groundstation.regression import OffloadRegression

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_EPS = 1e-9


class AllocatorKind(StrEnum):
    A3D = "a3d"  # Algorithm 1
    EVEN = "even"  # lambda / n each, drones told so
    AGNOSTIC = "agnostic"  # lambda / n each, drones told they own all lambda
    NOBOUNDS = "nobounds"  # Algorithm 1's initialisation only (Eq. 5)


@dataclass(frozen=True)
class Allocation:
    """One allocation round. Arrays are indexed like the input bandwidths."""

    told_cores: FloatArray  # s_i as the drone is told it (what its scheduler sees)
    enforced_cores: FloatArray  # what its container gets
    offload_ratio: FloatArray  # f_i = R(b_i)
    kind: AllocatorKind


def _check_inputs(f: FloatArray, total_cores: float, upper: float, lower: float) -> None:
    if f.ndim != 1:
        raise ValueError(f"offload ratios must be a vector, got shape {f.shape}")
    if not (np.isfinite(f).all() and (f >= 0).all()):
        raise ValueError("offload ratios must be finite and non-negative")
    if not (math.isfinite(total_cores) and total_cores >= 0):
        raise ValueError(f"total cores must be finite and >= 0, got {total_cores}")
    if not (0 < lower <= upper and math.isfinite(upper)):
        raise ValueError(f"need 0 < lower bound <= upper bound, got l={lower}, h={upper}")


def initial_shares(offload_ratio: npt.ArrayLike, total_cores: float) -> FloatArray:
    """Eq. (5): s_i = lambda f_i / sum f (all zero when nobody offloads)."""
    f = np.asarray(offload_ratio, dtype=float)
    total_f = float(f.sum())
    if total_f <= 0:
        return np.zeros_like(f)
    return total_cores * (f / total_f)


def _drop_smallest(values: FloatArray, k: int) -> BoolArray:
    """Mask of the k smallest values; among equal ones the highest indices go first. O(n)."""
    n = values.size
    drop = np.zeros(n, dtype=bool)
    if k <= 0:
        return drop
    if k >= n:
        drop[:] = True
        return drop
    kth = float(np.partition(values, k - 1)[k - 1])
    below = values < kth
    drop |= below
    missing = k - int(below.sum())
    ties = np.flatnonzero(values == kth)
    drop[ties[ties.size - missing :]] = True
    return drop


def _fill_capped(base: FloatArray, weight: FloatArray, surplus: float, cap: float) -> FloatArray:
    """Add ``surplus`` to ``base`` in proportion to ``weight`` (> 0), none beyond ``cap``.

    Proportional means ``base + t * weight`` with one level t; an element that would pass
    the cap stops there and the others share what is left (water filling). What all of
    them together cannot take is left over.
    """
    room = np.maximum(cap - base, 0.0)
    t_full = room / weight  # the level at which each element is full
    order = np.argsort(t_full, kind="stable")
    t_sorted = t_full[order]
    # With the first j (in t_full order) full: taken(t) = filled[j] + t * w_rest[j].
    filled = np.concatenate(([0.0], np.cumsum(room[order])))
    w_rest = np.concatenate((np.cumsum(weight[order][::-1])[::-1], [0.0]))
    t = math.inf
    for j in range(base.size):
        level = (surplus - filled[j]) / w_rest[j]
        if level <= t_sorted[j]:
            t = level
            break
    return base + np.minimum(t * weight, room)


def network_aware_shares(
    offload_ratio: npt.ArrayLike,
    total_cores: float,
    upper_bound: float = DEFAULT_UPPER_BOUND_CORES,
    lower_bound: float = DEFAULT_LOWER_BOUND_CORES,
    *,
    cap_surplus: bool = True,
) -> FloatArray:
    """Algorithm 1 from the offloading ratios (lines 2-20). See the module docstring."""
    f = np.asarray(offload_ratio, dtype=float)
    _check_inputs(f, total_cores, upper_bound, lower_bound)
    h, low = upper_bound, lower_bound
    s = initial_shares(f, total_cores)
    if f.size == 0 or not (s > 0).any():
        return s
    init = s.copy()
    psi = s > h
    s_plus = abs(float(s[psi].sum()) - int(psi.sum()) * h)
    s[psi] = h
    # f_i = 0 gives s_i = 0: that drone never offloads, so it is no member of Phi.
    phi = (s < low) & (f > 0)
    s_minus = abs(float(s[phi].sum()) - int(phi.sum()) * low)
    s[phi] = low
    theta = ~psi & ~phi & (f > 0)
    delta = s_plus - s_minus
    if delta < 0:
        # The loop of lines 10-19: each dropped drone frees l. Least k with S+ - S- + k l >= 0.
        k = math.ceil((s_minus - s_plus) / low - _EPS)
        phi_idx = np.flatnonzero(phi)
        k = min(max(k, 1), phi_idx.size)
        dropped = phi_idx[_drop_smallest(init[phi_idx], k)]
        s[dropped] = 0.0
        s_minus -= k * low
        delta = s_plus - s_minus
    if delta > 0 and theta.any():
        if cap_surplus:
            s[theta] = _fill_capped(s[theta], f[theta], delta, h)
        else:
            s[theta] += delta * f[theta] / f[theta].sum()
    return s


def allocate(
    kind: AllocatorKind | str,
    bandwidth_mbit_s: npt.ArrayLike,
    regression: OffloadRegression,
    total_cores: float,
    upper_bound: float = DEFAULT_UPPER_BOUND_CORES,
    lower_bound: float = DEFAULT_LOWER_BOUND_CORES,
    *,
    cap_surplus: bool = True,
) -> Allocation:
    """One allocation round for drones with the given (known, non-NaN) bandwidths."""
    kind = AllocatorKind(kind)
    b = np.asarray(bandwidth_mbit_s, dtype=float)
    f = regression.ratios(b)
    n = b.size
    if kind is AllocatorKind.EVEN or kind is AllocatorKind.AGNOSTIC:
        even = np.full(n, total_cores / n if n else 0.0)
        told = np.full(n, float(total_cores)) if kind is AllocatorKind.AGNOSTIC else even
        return Allocation(told, even, f, kind)
    if kind is AllocatorKind.NOBOUNDS:
        s = initial_shares(f, total_cores)
    else:
        s = network_aware_shares(f, total_cores, upper_bound, lower_bound, cap_surplus=cap_surplus)
    return Allocation(s, s.copy(), f, kind)


def quantize_shares(
    shares: npt.ArrayLike,
    total_cores: float,
    step: float = DEFAULT_STEP_CORES,
    upper_bound: float = math.inf,
) -> FloatArray:
    """Shares in whole ``step``s (the kernel's granularity), summing to at most ``total_cores``.

    Each share is floored to a step; the steps this frees (up to what ``total_cores``
    allows) go back one each to the largest remainders, never to a zero share and never
    beyond ``upper_bound``. A share in [l, h] stays in [l, h] when l and h are whole steps.
    """
    s = np.asarray(shares, dtype=float)
    if step <= 0:
        raise ValueError(f"step must be positive, got {step}")
    units = np.floor(s / step + _EPS)
    rem = s / step - units
    budget = math.floor(total_cores / step + _EPS) - int(units.sum())
    cap_units = math.floor(upper_bound / step + _EPS) if math.isfinite(upper_bound) else None
    eligible = (s > 0) & (rem > _EPS)
    if cap_units is not None:
        eligible &= units < cap_units
    if budget > 0 and eligible.any():
        cand = np.flatnonzero(eligible)
        order = cand[np.argsort(-rem[cand], kind="stable")]
        units[order[:budget]] += 1
    return np.round(units * step, 10)
