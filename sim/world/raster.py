"""Top-down rasterisation of a route: one square tile of the ground map at a time.

A tile pixel's content follows from its road coordinates (s along the centreline,
lateral offset l, right positive), computed exactly per primitive: road vs roadside
bands by |l|, lane markings and concrete joints by (s, l), shadows and tunnel floors by
their s-range. Every boundary is box-filtered to the pixel size (1-D coverage), so a
12 cm line in a 64 cm pixel shows up as a faint 19 % streak rather than flickering in
and out: the map pyramid carries the right mean at every level.

Map pixel convention at level k (pixel size ``p = BASE_TEXEL_M * 2**k``): global pixel
(row R, col C) has its centre at north = -(R + 0.5) p, east = (C + 0.5) p; rows run
south, columns east. A tile (ti, tj) holds rows ti*TILE_PX ..., columns tj*TILE_PX ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from sim.world.geometry import Centreline, Pose2D, Primitive
from sim.world.route import LineMarking, Route, TextureSpec
from sim.world.textures import (
    BASE_TEXEL_M,
    Texture,
    concrete_joints,
    edge_coverage,
    line_coverage,
    synthesise,
)

TILE_PX = 256
# The road is extended straight beyond both ends so the ground never stops at the
# route's last metre (pose_at extrapolates the same way).
EXTENSION_M = 400.0
# Obstacles darken the ground under them (soft contact shadow).
CONTACT_SHADOW = 0.35
# Tunnel light falls off over this distance inside each portal.
PORTAL_FADE_M = 6.0

F32 = NDArray[np.float32]
_FAR_M = 1.0e4  # lateral offset given to pixels beyond the roadside extent
_COORD_STRIDE = 4


def level_texel_m(level: int) -> float:
    return BASE_TEXEL_M * (2**level)


@dataclass(frozen=True)
class _Layer:
    texture: Texture
    inner_m: float  # distance of the band's inner edge from the centreline
    outer_m: float


class RouteRaster:
    """Rasterises tiles of one route's ground (seeded textures; pure and repeatable)."""

    def __init__(self, route: Route, texture_seed: int, levels: int) -> None:
        self.route = route
        self.levels = levels
        cl = route.centreline
        back = Pose2D(
            cl.start.north_m - EXTENSION_M * math.cos(cl.start.heading_rad),
            cl.start.east_m - EXTENSION_M * math.sin(cl.start.heading_rad),
            cl.start.heading_rad,
        )
        segs = [(EXTENSION_M, 0.0)]
        segs += [(p.length_m, p.angle_rad) for p in cl.primitives]
        segs.append((EXTENSION_M, 0.0))
        self._cl = Centreline(back, segs)  # s here = route s + EXTENSION_M
        self._textures: dict[TextureSpec, Texture] = {}

        def tex(spec: TextureSpec) -> Texture:
            if spec not in self._textures:
                self._textures[spec] = synthesise(spec, texture_seed, levels)
            return self._textures[spec]

        hw = route.half_width_m
        self.surface = tex(route.surface)
        self.background = tex(route.background)
        self.layers: dict[int, list[_Layer]] = {}
        for side, bands in ((1, route.right), (-1, route.left)):
            layers, inner = [], hw
            for b in bands:
                layers.append(_Layer(tex(b.texture), inner, inner + b.width_m))
                inner += b.width_m
            self.layers[side] = layers
        left, right = route.roadside_extent_m
        self.extent_m = max(
            left, right, hw + max((t.wall_offset_m for t in route.tunnels), default=0)
        )
        # Primitive bounding boxes grown by the extent, for culling.
        self._boxes = np.array([_bbox(p, self.extent_m + 1.0) for p in self._cl.primitives])
        self._obstacles = np.array(
            [
                (o.north_m, o.east_m, max(o.radius_m, o.crown_radius_m, o.width_m / 2.0) * 1.3)
                for o in route.obstacles
            ]
        ).reshape(-1, 3)

    @property
    def background_mean(self) -> float:
        return self.background.mean

    def tile(self, level: int, ti: int, tj: int) -> NDArray[np.uint8]:
        """Tile (ti, tj) of ``level`` as uint8 [TILE_PX, TILE_PX]."""
        p = level_texel_m(level)
        r0, c0 = ti * TILE_PX, tj * TILE_PX
        north0 = -(r0 + 0.5) * p  # centre of the tile's top-left pixel
        east0 = (c0 + 0.5) * p
        n = TILE_PX
        out = self._textured(self.background, level, r0, c0, north0, east0)
        road = self._road_coords(north0, east0, p)
        if road is not None:
            s, lat = road
            self._compose(out, s, lat, level, r0, c0, north0, east0, p)
        self._contact_shadows(out, north0, east0, p)
        return np.clip(out, 0, 255).astype(np.uint8).reshape(n, n)

    # -- pieces ------------------------------------------------------------------------
    def _textured(
        self, t: Texture, level: int, r0: int, c0: int, north0: float, east0: float
    ) -> F32:
        p = level_texel_m(level)
        d = t.detail(level, r0, c0, TILE_PX, TILE_PX).astype(np.float32)
        return d * t.patch_factor(north0, east0, p, TILE_PX, TILE_PX)

    def _road_coords(self, north0: float, east0: float, p: float) -> tuple[F32, F32] | None:
        """(s, l) of every tile pixel w.r.t. the closest primitive, or None when the
        tile lies wholly beyond the roadside extent. s is in route coordinates."""
        size = TILE_PX * p
        n_hi, n_lo = north0 + p / 2, north0 - size + p / 2
        e_lo, e_hi = east0 - p / 2, east0 + size - p / 2
        b = self._boxes
        hit = np.flatnonzero(
            (b[:, 0] <= n_hi) & (b[:, 1] >= n_lo) & (b[:, 2] <= e_hi) & (b[:, 3] >= e_lo)
        )
        if hit.size == 0:
            return None
        # Road coordinates are smooth, so they are computed on a grid every
        # _COORD_STRIDE pixels (corners included) and interpolated bilinearly; the error
        # is below 1 mm for the tightest allowed curve.
        g = TILE_PX // _COORD_STRIDE + 1
        step = p * _COORD_STRIDE
        north = (north0 - step * np.arange(g, dtype=np.float64))[:, None]
        east = (east0 + step * np.arange(g, dtype=np.float64))[None, :]
        best_d = np.full((g, g), np.inf)
        best_s = np.zeros((g, g))
        best_l = np.full((g, g), _FAR_M)
        for i in hit:
            prim = self._cl.primitives[int(i)]
            ds, lat, dist = _project_grid(prim, north, east)
            better = dist < best_d
            best_d = np.where(better, dist, best_d)
            best_s = np.where(better, prim.s0_m + ds - EXTENSION_M, best_s)
            best_l = np.where(better, lat, best_l)
        # A finite sentinel (not inf) keeps every later formula free of NaN.
        best_l[best_d > self.extent_m + 2 * step] = _FAR_M
        up = np.array([[1.0 / _COORD_STRIDE, 0.0, 0.0], [0.0, 1.0 / _COORD_STRIDE, 0.0]])

        def fine(a: NDArray[np.float64]) -> F32:
            return np.asarray(
                cv2.warpAffine(
                    a.astype(np.float32),
                    up,
                    (TILE_PX, TILE_PX),
                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                    borderMode=cv2.BORDER_REPLICATE,
                ),
                np.float32,
            )

        return fine(best_s), fine(best_l)

    def _compose(
        self,
        out: F32,
        s: F32,
        lat: F32,
        level: int,
        r0: int,
        c0: int,
        north0: float,
        east0: float,
        p: float,
    ) -> None:
        route = self.route
        hw = route.half_width_m
        finite = lat < 0.5 * _FAR_M
        for side in (1, -1):
            ls = np.where(finite, side * lat, -_FAR_M).astype(np.float32)
            on = ls > -p
            if not on.any():
                continue
            lo, hi = float(ls[on].min()), float(ls[on].max())
            for layer in reversed(self.layers[side]):
                # Skip a band that misses the tile or that inner bands cover entirely.
                if lo > layer.outer_m + p or hi < layer.inner_m - p:
                    continue
                a = edge_coverage(layer.outer_m - ls, p) * on
                tex = self._textured(layer.texture, level, r0, c0, north0, east0)
                out += a * (tex - out)
        flat_l = lat.ravel()
        road = np.flatnonzero(np.abs(flat_l) < hw + p)
        if road.size == 0:
            return
        # Road surface, joints, tracks and markings only where the road is.
        l_r = flat_l[road]
        s_r = s.ravel()[road]
        a = edge_coverage(hw - np.abs(l_r), p)
        surface = self._textured(self.surface, level, r0, c0, north0, east0).ravel()[road]
        spec = route.surface
        if spec.joint_spacing_m > 0:
            j = concrete_joints(s_r, l_r + hw, spec.joint_spacing_m, p)
            surface *= 1.0 - spec.joint_darkness * j
        if spec.kind == "asphalt":
            # Tyre tracks: slightly darker bands in each lane (polished, oil).
            lanes = [-hw / 2, hw / 2] if hw >= 2.5 else [0.0]
            for c in lanes:
                for off in (-0.8, 0.8):
                    surface *= 1.0 - 0.06 * line_coverage(np.abs(l_r - c - off), 0.5, p)
        flat = out.reshape(-1)
        v = flat[road]
        v += a * (surface - v)
        self._markings(v, s_r, l_r, p)
        flat[road] = v
        self._shadows(out, s, lat, p)

    def _markings(self, out: F32, s: F32, lat: F32, p: float) -> None:
        route = self.route
        hw = route.half_width_m
        m = route.markings
        lines: list[tuple[LineMarking, float]] = []
        if m.centre.style != "none":
            lines.append((m.centre, 0.0))
        if m.edges.style != "none":
            lines += [(m.edges, -(hw - m.edges.inset_m)), (m.edges, hw - m.edges.inset_m)]
        for mk, l0 in lines:
            d = np.abs(lat - l0)
            near = np.flatnonzero(d < mk.width_m / 2 + p)
            if near.size == 0:
                continue
            cov = line_coverage(d[near], mk.width_m, p)
            if mk.style == "dashed":
                cov *= _dash_coverage(s[near], mk.dash_m, mk.gap_m, p)
            paint = 255.0 * mk.brightness
            out[near] += cov * (paint - out[near])

    def _shadows(self, out: F32, s: F32, lat: F32, p: float) -> None:
        route = self.route
        if not route.shadows and not route.tunnels:
            return
        s_lo, s_hi = float(s.min()), float(s.max())
        for sh in route.shadows:
            if s_hi < sh.s_start_m - 2.0 or s_lo > sh.s_end_m + 2.0:
                continue
            a = _soft_span(s, sh.s_start_m, sh.s_end_m, 2.0) * _soft_span(
                lat, -sh.left_m, sh.right_m, 1.0
            )
            out *= 1.0 - sh.darkness * a
        for t in route.tunnels:
            if s_hi < t.s_start_m or s_lo > t.s_end_m:
                continue
            w = route.half_width_m + t.wall_offset_m
            inside = _soft_span(s, t.s_start_m, t.s_end_m, PORTAL_FADE_M, inward=True)
            a = inside * _soft_span(lat, -w, w, max(p, 0.05))
            out *= 1.0 - (1.0 - t.brightness) * a

    def _contact_shadows(self, out: F32, north0: float, east0: float, p: float) -> None:
        if not len(self._obstacles):
            return
        size = TILE_PX * p
        cn, ce = north0 - size / 2, east0 + size / 2
        ob = self._obstacles
        near = np.flatnonzero(
            (np.abs(ob[:, 0] - cn) < size / 2 + 3 * ob[:, 2])
            & (np.abs(ob[:, 1] - ce) < size / 2 + 3 * ob[:, 2])
        )
        for i in near:
            on, oe, r = ob[int(i)]
            rc, cc = (north0 - on) / p, (oe - east0) / p  # centre in tile pixels
            half = math.ceil(2.5 * r / p) + 1
            ra, rb = max(int(rc) - half, 0), min(int(rc) + half + 1, TILE_PX)
            ca, cb = max(int(cc) - half, 0), min(int(cc) + half + 1, TILE_PX)
            if ra >= rb or ca >= cb:
                continue
            yy = (np.arange(ra, rb)[:, None] - rc) * p
            xx = (np.arange(ca, cb)[None, :] - cc) * p
            d2 = (yy**2 + xx**2) / (r * r)
            out[ra:rb, ca:cb] *= (1.0 - CONTACT_SHADOW * np.exp(-d2)).astype(np.float32)


def _bbox(prim: Primitive, grow: float) -> tuple[float, float, float, float]:
    """(north_min, north_max, east_min, east_max) of a primitive, grown by ``grow``."""
    ds = np.linspace(0.0, prim.length_m, max(2, int(prim.length_m / 2.0) + 2))
    pts = [prim.pose_at(float(d)) for d in ds]
    n = [q.north_m for q in pts]
    e = [q.east_m for q in pts]
    return min(n) - grow, max(n) + grow, min(e) - grow, max(e) + grow


def _project_grid(
    prim: Primitive, north: NDArray[np.float64], east: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Vectorised :meth:`Primitive.project` over a grid (north column x east row)."""
    p = prim.start
    if not prim.is_arc:
        fn, fe = p.forward
        dn, de = north - p.north_m, east - p.east_m
        along = dn * fn + de * fe
        lat = -dn * fe + de * fn
        clamped = np.clip(along, 0.0, prim.length_m)
        dist = np.sqrt((along - clamped) ** 2 + lat**2)
        return np.broadcast_to(clamped, dist.shape), np.broadcast_to(lat, dist.shape), dist
    sign = 1.0 if prim.angle_rad > 0 else -1.0
    cn, ce = prim.centre()
    dn, de = north - cn, east - ce
    r = np.sqrt(dn**2 + de**2)
    polar = np.arctan2(de, dn)
    polar0 = math.atan2(p.east_m - ce, p.north_m - cn)
    sweep = ((polar - polar0 + math.pi) % (2 * math.pi) - math.pi) * sign
    total = abs(prim.angle_rad)
    outside = (sweep < 0.0) | (sweep > total)
    gap0 = np.abs((sweep + math.pi) % (2 * math.pi) - math.pi)
    gap1 = np.abs((sweep - total + math.pi) % (2 * math.pi) - math.pi)
    clamped = np.where(outside, np.where(gap0 <= gap1, 0.0, total), sweep)
    # Lateral from the radius (right of travel is towards the centre for a right turn),
    # distance including the angular overshoot beyond a clamped end.
    lat = sign * (prim.radius_m - r)
    foot_polar = polar0 + sign * clamped
    fn_ = cn + prim.radius_m * np.cos(foot_polar)
    fe_ = ce + prim.radius_m * np.sin(foot_polar)
    dist = np.sqrt((north - fn_) ** 2 + (east - fe_) ** 2)
    # Beyond a clamped end, the lateral is measured against the end's tangent.
    if outside.any():
        heading = p.heading_rad + sign * clamped
        lat_end = -(north - fn_) * np.sin(heading) + (east - fe_) * np.cos(heading)
        lat = np.where(outside, lat_end, lat)
    return clamped * prim.radius_m, lat, dist


def _dash_coverage(s: F32, dash_m: float, gap_m: float, p: float) -> F32:
    period = dash_m + gap_m
    x = s % period
    cov = np.zeros_like(s)
    for k in (-1.0, 0.0, 1.0):
        lo = np.maximum(x - p / 2, k * period)
        hi = np.minimum(x + p / 2, k * period + dash_m)
        cov += np.clip(hi - lo, 0.0, None)
    return np.clip(cov / p, 0.0, 1.0).astype(np.float32)


def _soft_span(x: F32, lo: float, hi: float, soft: float, inward: bool = False) -> F32:
    """1 inside [lo, hi], ramping to 0 over ``soft`` metres (inside the span if
    ``inward``, centred on the ends otherwise)."""
    if inward:
        a = np.minimum((x - lo) / soft, (hi - x) / soft)
    else:
        a = np.minimum((x - lo) / soft + 0.5, (hi - x) / soft + 0.5)
    return np.clip(a, 0.0, 1.0).astype(np.float32)
