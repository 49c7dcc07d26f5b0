"""Centrelines from points: a drawn road (GPX, a ground-station plan) or a flown track.

The labels (:mod:`sim.world.labels`) need a :class:`~sim.world.geometry.Centreline`:
arc length, projection and the pose at any arc length. A list of points becomes one in
three steps:

1. :func:`resample` - equally spaced points along the path (duplicates and hovering
   removed, corners kept);
2. :func:`smooth` - a Gaussian along the arc length, ``sigma_m`` metres: a drawn road's
   vertices or a track's jitter go, bends stay (a circle of radius R shrinks by about
   ``sigma_m**2 / (2 R)``: 0.1 m at 2 m on a 20 m radius);
3. :func:`centreline_through` - a chain of short arcs, one per interval, each turning
   from the tangent at one point to the tangent at the next (tangents: the mean of the
   neighbouring chord directions) with the length that makes its chord the interval's:
   heading continuous, and the position error of one arc cancels in the next instead of
   adding up (through the shipped routes' centrelines sampled every 2 m: within 7 cm
   on coastline, 13 cm in campus's 6 m radius bend, where the samples cut the corner).

Pure functions of numpy arrays of (north, east) in metres.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from a3d.errors import ConfigError
from sim.world.geometry import Centreline, Pose2D, wrap_angle

FloatArray = NDArray[np.float64]
MIN_PATH_M = 2.0
# Arcs of 0.5 m: the chain then follows a 6 m radius bend within 4 cm (1 m: 16 cm; the
# error grows as the square of the step, where a straight meets an arc).
ARC_STEP_M = 0.5
SMOOTH_STEP_M = 0.25  # the spacing the Gaussian works on


def path_length_m(points: FloatArray) -> float:
    if len(points) < 2:
        return 0.0
    return float(np.hypot(*np.diff(points, axis=0).T).sum())


def resample(points: FloatArray, step_m: float) -> FloatArray:
    """Points every ``step_m`` metres along the polyline through ``points`` ([N, 2])."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(p)):
        raise ConfigError("centreline: a point is not a finite number")
    seg = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
    keep = np.concatenate([[True], seg > 1e-6])
    p = p[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 1e-6])])
    if len(p) < 2 or s[-1] < MIN_PATH_M:
        raise ConfigError(
            f"centreline: the points span {s[-1]:.1f} m of path; need at least {MIN_PATH_M:g} m"
        )
    n = max(2, math.floor(s[-1] / step_m) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)


def smooth(points: FloatArray, step_m: float, sigma_m: float) -> FloatArray:
    """Equally spaced points (``step_m`` apart) smoothed by a Gaussian of ``sigma_m``
    metres along the path. The path is continued beyond each end by its point
    reflection there (``2 p_0 - p_k``), so a straight stays straight and the ends stay
    where they are instead of moving inwards."""
    p = np.asarray(points, dtype=np.float64)
    if sigma_m <= 0.0 or len(p) < 3:
        return p
    half = math.ceil(3.0 * sigma_m / step_m)
    k = np.exp(-0.5 * (np.arange(-half, half + 1) * step_m / sigma_m) ** 2)
    k /= k.sum()
    idx = np.arange(-half, len(p) + half)
    before = np.clip(-idx, 0, len(p) - 1)  # reflection index at the start
    after = np.clip(2 * (len(p) - 1) - idx, 0, len(p) - 1)
    inside = np.clip(idx, 0, len(p) - 1)
    padded = np.where(
        (idx < 0)[:, None],
        2.0 * p[0] - p[before],
        np.where((idx >= len(p))[:, None], 2.0 * p[-1] - p[after], p[inside]),
    )
    return np.stack([np.convolve(padded[:, i], k, mode="valid") for i in (0, 1)], axis=1)


def centreline_through(points: FloatArray) -> Centreline:
    """A chain of arcs through equally spaced ``points`` ([N, 2], N >= 2), see module doc."""
    p = np.asarray(points, dtype=np.float64)
    d = np.diff(p, axis=0)
    chord = np.hypot(d[:, 0], d[:, 1])
    if len(p) < 2 or np.any(chord <= 1e-9):
        raise ConfigError("centreline: needs at least two distinct, equally spaced points")
    direction = np.arctan2(d[:, 1], d[:, 0])
    tangent = np.empty(len(p))
    tangent[0], tangent[-1] = direction[0], direction[-1]
    if len(d) >= 2:  # the ends: half a step's turn beyond the first and last chord
        tangent[0] -= wrap_angle(direction[1] - direction[0]) / 2.0
        tangent[-1] += wrap_angle(direction[-1] - direction[-2]) / 2.0
    for i in range(1, len(p) - 1):
        tangent[i] = direction[i - 1] + wrap_angle(direction[i] - direction[i - 1]) / 2.0
    segments: list[tuple[float, float]] = []
    for i in range(len(d)):
        turn = wrap_angle(tangent[i + 1] - tangent[i])
        half = turn / 2.0
        length = chord[i] if abs(half) < 1e-9 else chord[i] * half / math.sin(half)
        segments.append((float(length), float(turn) if abs(turn) > 1e-9 else 0.0))
    start = Pose2D(float(p[0, 0]), float(p[0, 1]), float(tangent[0]))
    return Centreline(start, segments)


def centreline_from_points(
    points: FloatArray, sigma_m: float = 0.0, step_m: float = ARC_STEP_M
) -> Centreline:
    """:func:`resample`, :func:`smooth` (if ``sigma_m`` > 0) and :func:`centreline_through`."""
    fine = resample(points, SMOOTH_STEP_M)
    if sigma_m > 0:
        fine = smooth(fine, SMOOTH_STEP_M, sigma_m)
    return centreline_through(resample(fine, step_m))


def thin(points: FloatArray, min_step_m: float) -> FloatArray:
    """The points each at least ``min_step_m`` from the last one kept: a hover's jitter
    or a slow stretch's crowd of samples become a few points."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return p
    kept = [p[0]]
    for q in p[1:]:
        if math.hypot(q[0] - kept[-1][0], q[1] - kept[-1][1]) >= min_step_m:
            kept.append(q)
    return np.array(kept)


def centreline_from_tracks(tracks: list[FloatArray], sigma_m: float) -> Centreline:
    """The mean path of several flown tracks of one road, smoothed over ``sigma_m``.

    The first track (thinned, smoothed) is the reference; every track's points are
    projected onto it, their lateral offsets averaged in bins of :data:`ARC_STEP_M`
    along it and smoothed over ``sigma_m`` again, and the reference moved by that mean
    offset. The order of a track's points does not matter (a track flown the other way
    counts the same), only where they are.
    """
    thinned = [thin(t, SMOOTH_STEP_M) for t in tracks]
    usable = [t for t in thinned if len(t) >= 2 and path_length_m(t) >= MIN_PATH_M]
    if not usable:
        raise ConfigError(
            f"the flown tracks are too short for a centreline (need {MIN_PATH_M:g} m of path)"
        )
    ref = centreline_from_points(usable[0], sigma_m)
    if len(usable) == 1:
        return ref
    n_bins = math.ceil(ref.length_m / ARC_STEP_M) + 1
    total, count = np.zeros(n_bins), np.zeros(n_bins)
    for t in usable:
        proj = [ref.project(float(n), float(e)) for n, e in t]
        s = np.array([p.s_m for p in proj])
        lat = np.array([p.lateral_m for p in proj])
        inside = (s > 0.0) & (s < ref.length_m)
        b = np.clip(np.round(s[inside] / ARC_STEP_M).astype(int), 0, n_bins - 1)
        np.add.at(total, b, lat[inside])
        np.add.at(count, b, 1.0)
    grid = np.arange(n_bins) * ARC_STEP_M
    have = count > 0
    mean = np.interp(grid, grid[have], total[have] / count[have])
    if sigma_m > 0:
        half = math.ceil(3.0 * sigma_m / ARC_STEP_M)
        k = np.exp(-0.5 * (np.arange(-half, half + 1) * ARC_STEP_M / sigma_m) ** 2)
        mean = np.convolve(np.pad(mean, half, mode="edge"), k / k.sum(), mode="valid")
    n, e, h = ref.sample(np.minimum(grid, ref.length_m))
    moved = np.stack([n - np.sin(h) * mean, e + np.cos(h) * mean], axis=1)
    return centreline_through(resample(moved, ARC_STEP_M))
