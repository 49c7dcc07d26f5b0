"""Centreline geometry: straights and arcs chained in the local NED plane.

Frame: PX4 local NED, ``north`` = x, ``east`` = y; heading (yaw) 0 = north, clockwise
positive. A point's lateral offset is positive to the *right* of the centreline's
direction of travel. Arc angles are positive for right (clockwise) turns.

Everything is exact per primitive (no sampling error): ``pose_at`` evaluates the
straight or arc that holds ``s``, and ``project`` finds candidate primitives from a
coarse sample table and then projects onto each one analytically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Spacing of the coarse table used only to find candidate primitives for ``project``.
_TABLE_STEP_M = 0.5


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose2D:
    """A position on the ground plane and a heading (rad, 0 = north, clockwise)."""

    north_m: float
    east_m: float
    heading_rad: float

    @property
    def forward(self) -> tuple[float, float]:
        return math.cos(self.heading_rad), math.sin(self.heading_rad)

    @property
    def right(self) -> tuple[float, float]:
        return -math.sin(self.heading_rad), math.cos(self.heading_rad)


@dataclass(frozen=True)
class Projection:
    """Where a point lies relative to the centreline."""

    s_m: float  # arc length of the closest centreline point (clamped to [0, length])
    lateral_m: float  # signed offset, right of the direction of travel positive
    heading_rad: float  # centreline heading at s
    distance_m: float  # Euclidean distance to that centreline point


@dataclass(frozen=True)
class Primitive:
    """One straight (``angle_rad == 0``) or arc of the centreline, starting at ``s0_m``."""

    s0_m: float
    length_m: float
    start: Pose2D
    radius_m: float  # inf for a straight
    angle_rad: float  # signed turn over the primitive; > 0 turns right

    @property
    def is_arc(self) -> bool:
        return self.angle_rad != 0.0

    @property
    def curvature_1_m(self) -> float:
        """Signed curvature: > 0 for a right turn."""
        return self.angle_rad / self.length_m if self.is_arc else 0.0

    def centre(self) -> tuple[float, float]:
        """The arc's centre (on the side it turns to)."""
        side = 1.0 if self.angle_rad > 0 else -1.0
        rn, re = self.start.right
        return (
            self.start.north_m + side * self.radius_m * rn,
            self.start.east_m + side * self.radius_m * re,
        )

    def pose_at(self, ds: float) -> Pose2D:
        """The pose ``ds`` metres after the primitive's start (extrapolates beyond it)."""
        p = self.start
        if not self.is_arc:
            fn, fe = p.forward
            return Pose2D(p.north_m + ds * fn, p.east_m + ds * fe, p.heading_rad)
        k = self.curvature_1_m
        dh = k * ds
        h = p.heading_rad + dh
        # Chord of an arc: length 2 R sin(dh / 2) along the mean heading.
        chord = 2.0 * math.sin(dh / 2.0) / k
        hm = p.heading_rad + dh / 2.0
        return Pose2D(p.north_m + chord * math.cos(hm), p.east_m + chord * math.sin(hm), h)

    def project(self, north_m: float, east_m: float) -> tuple[float, float, float]:
        """(ds clamped to the primitive, lateral offset, distance to the projected point)."""
        p = self.start
        if not self.is_arc:
            fn, fe = p.forward
            dn, de = north_m - p.north_m, east_m - p.east_m
            along = min(max(dn * fn + de * fe, 0.0), self.length_m)
            lat = -dn * fe + de * fn
            q = self.pose_at(along)
            return along, lat, math.hypot(north_m - q.north_m, east_m - q.east_m)
        cn, ce = self.centre()
        r = math.hypot(north_m - cn, east_m - ce)
        if r < 1e-9:  # the centre itself: every point of the arc is equally close
            return 0.0, (self.radius_m if self.angle_rad > 0 else -self.radius_m), self.radius_m
        # Heading of the tangent at the point's polar angle around the centre.
        polar = math.atan2(east_m - ce, north_m - cn)
        polar0 = math.atan2(p.east_m - ce, p.north_m - cn)
        sweep = wrap_angle(polar - polar0) * (1.0 if self.angle_rad > 0 else -1.0)
        total = abs(self.angle_rad)
        # The point's angle along the arc, clamped; beyond either end pick the nearer end.
        if sweep < 0.0 or sweep > total:
            gap_start = abs(wrap_angle(sweep))
            gap_end = abs(wrap_angle(sweep - total))
            sweep = 0.0 if gap_start <= gap_end else total
        ds = sweep * self.radius_m
        q = self.pose_at(ds)
        rn, re = q.right
        lat = (north_m - q.north_m) * rn + (east_m - q.east_m) * re
        return ds, lat, math.hypot(north_m - q.north_m, east_m - q.east_m)


class Centreline:
    """A chain of primitives with arc-length access and projection."""

    def __init__(self, start: Pose2D, segments: list[tuple[float, float]]) -> None:
        """``segments``: (length_m, angle_rad) per primitive; angle 0 is a straight."""
        prims: list[Primitive] = []
        pose, s = start, 0.0
        for length, angle in segments:
            if not length > 0.0:
                raise ValueError(f"segment length must be > 0, got {length}")
            radius = abs(length / angle) if angle != 0.0 else math.inf
            prim = Primitive(s, length, pose, radius, angle)
            prims.append(prim)
            pose = prim.pose_at(length)
            s += length
        if not prims:
            raise ValueError("a centreline needs at least one segment")
        self.primitives: tuple[Primitive, ...] = tuple(prims)
        self.length_m: float = s
        self.start: Pose2D = start
        self.end: Pose2D = pose
        self._starts = np.array([p.s0_m for p in prims])
        table_s = np.arange(0.0, s + _TABLE_STEP_M, _TABLE_STEP_M)
        table_s[-1] = min(table_s[-1], s)
        self._table_s = table_s
        self._table_ne = self.sample_ne(table_s)

    def _index(self, s_m: float) -> int:
        i = int(np.searchsorted(self._starts, s_m, side="right")) - 1
        return min(max(i, 0), len(self.primitives) - 1)

    def pose_at(self, s_m: float) -> Pose2D:
        """Pose at arc length ``s_m``; beyond the ends the end straights are extended."""
        if s_m <= 0.0:
            return _extend(self.start, s_m)
        if s_m >= self.length_m:
            return _extend(self.end, s_m - self.length_m)
        prim = self.primitives[self._index(s_m)]
        return prim.pose_at(s_m - prim.s0_m)

    def curvature_at(self, s_m: float) -> float:
        """Signed curvature (1/m, > 0 turning right); 0 beyond the ends."""
        if s_m < 0.0 or s_m > self.length_m:
            return 0.0
        return self.primitives[self._index(s_m)].curvature_1_m

    def sample(self, s_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(north, east, heading) at each arc length of ``s_m``."""
        s_m = np.asarray(s_m, dtype=float)
        north = np.empty_like(s_m)
        east = np.empty_like(s_m)
        heading = np.empty_like(s_m)
        idx = np.clip(np.searchsorted(self._starts, s_m, side="right") - 1, 0, None)
        for i in np.unique(idx):
            prim = self.primitives[int(i)]
            m = idx == i
            ds = s_m[m] - prim.s0_m
            if i == len(self.primitives) - 1:
                # Past the end: along the final heading (pose_at of an arc would keep turning).
                over = np.maximum(ds - prim.length_m, 0.0)
                ds = np.minimum(ds, prim.length_m)
            else:
                over = np.zeros_like(ds)
            if i == 0:
                under = np.minimum(ds, 0.0)
                ds = np.maximum(ds, 0.0)
            else:
                under = np.zeros_like(ds)
            n, e, h = _prim_sample(prim, ds)
            ext = over + under
            north[m] = n + ext * np.cos(h)
            east[m] = e + ext * np.sin(h)
            heading[m] = h
        return north, east, heading

    def sample_ne(self, s_m: FloatArray) -> FloatArray:
        """[N, 2] (north, east) at each arc length."""
        n, e, _ = self.sample(s_m)
        return np.stack([n, e], axis=1)

    def project(
        self,
        north_m: float,
        east_m: float,
        s_hint_m: float | None = None,
        search_m: float = 30.0,
    ) -> Projection:
        """The closest centreline point to (north, east).

        With ``s_hint_m`` only centreline points within ``search_m`` of the hint are
        considered: a flight that tracks its own progress stays on its stretch of road
        where the route passes near itself.
        """
        d2 = (self._table_ne[:, 0] - north_m) ** 2 + (self._table_ne[:, 1] - east_m) ** 2
        if s_hint_m is not None:
            far = np.abs(self._table_s - s_hint_m) > search_m
            if not far.all():
                d2 = np.where(far, np.inf, d2)
        k = int(np.argmin(d2))
        s_k = float(self._table_s[k])
        lo = self._index(s_k - 2.0 * _TABLE_STEP_M)
        hi = self._index(s_k + 2.0 * _TABLE_STEP_M)
        best: tuple[float, float, float] | None = None
        for j in range(max(lo - 1, 0), min(hi + 2, len(self.primitives))):
            prim = self.primitives[j]
            ds, lat, dist = prim.project(north_m, east_m)
            if best is None or dist < best[2] - 1e-12:
                best = (prim.s0_m + ds, lat, dist)
        assert best is not None
        s, lat, dist = best
        return Projection(s, lat, self.pose_at(s).heading_rad, dist)


def _extend(p: Pose2D, ds: float) -> Pose2D:
    fn, fe = p.forward
    return Pose2D(p.north_m + ds * fn, p.east_m + ds * fe, p.heading_rad)


def _prim_sample(prim: Primitive, ds: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    p = prim.start
    if not prim.is_arc:
        fn, fe = p.forward
        return p.north_m + ds * fn, p.east_m + ds * fe, np.full_like(ds, p.heading_rad)
    k = prim.curvature_1_m
    dh = k * ds
    chord = 2.0 * np.sin(dh / 2.0) / k
    hm = p.heading_rad + dh / 2.0
    return p.north_m + chord * np.cos(hm), p.east_m + chord * np.sin(hm), p.heading_rad + dh
