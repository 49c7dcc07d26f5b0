"""Upright things above the ground: obstacles and tunnels, as flat-shaded polygons.

Every object becomes convex quads in world coordinates: a pole or a tree trunk is a
billboard facing the camera, a cone a billboard triangle, a box or car its visible
faces, a tree crown a disc, a tunnel its wall, ceiling, lamp and portal pieces. All
quads of a frame are transformed at once (numpy), clipped against the near plane where
needed, hazed by distance and drawn far to near with anti-aliased edges (the painter's
algorithm: objects stand on a flat ground and do not interpenetrate, so sorting by
distance gives the right occlusion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from sim.world.appearance import Appearance
from sim.world.camera import CameraView
from sim.world.route import Obstacle, Route

F64 = NDArray[np.float64]
_Balls = tuple[F64, F64, F64, F64, F64, F64]

_SHIFT = 4  # sub-pixel bits for OpenCV's drawing functions
_SCALE = float(1 << _SHIFT)
_CLAMP_PX = 1.0e5
VISIBLE_RANGE_M = 250.0
# Objects smaller than this on the image (in pixels) are not drawn at all.
_MIN_SIZE_PX = 0.15
_TUNNEL_CHUNK_M = 2.0
_PORTAL_MARGIN_M = 6.0  # portal face beyond the tunnel walls
_PORTAL_TOP_M = 3.0  # portal face above the ceiling
_LAMP_SPACING_M = 8.0
_WALL_ALBEDO = 0.5
_CEILING_ALBEDO = 0.4
_PORTAL_ALBEDO = 0.55
_LAMP_LIGHT = 2.5
_HAIRLINE_PX = 1.85  # what OpenCV's anti-aliased fill covers with a zero-width polygon


def _quad(a: F64, b: F64, z0: float, z1: float) -> F64:
    """Vertical quad over the ground segment a-b (north, east) from height z0 to z1."""
    return np.array(
        [[a[0], a[1], -z0], [b[0], b[1], -z0], [b[0], b[1], -z1], [a[0], a[1], -z1]], float
    )


@dataclass(frozen=True)
class _Boxes:
    """Static boxes (box obstacles, car bodies and cabins) as 5 faces each."""

    faces: F64  # [B, 5, 4, 3]: four sides, then the top
    normals: F64  # [B, 5, 3]
    mids: F64  # [B, 4, 2] side face midpoints (north, east)
    top_m: F64  # [B]
    albedo: F64  # [B]
    centre: F64  # [B, 3] for sorting
    order: F64  # [B] tie-break: larger is drawn later (a cabin after its body)


@dataclass(frozen=True)
class _Statics:
    """Static quads (tunnels): each with a light rule."""

    quads: F64  # [Q, 4, 3]
    albedo: F64  # [Q]
    light: F64  # [Q] light level when seen from the "inner" side (or always)
    outer_light: F64  # [Q] light level when seen from the other side
    anchor: F64  # [Q, 2] a point of the face (north, east)
    inner_dir: F64  # [Q, 2] direction of the inner side (zero: no side rule)
    normal: F64  # [Q, 3] lighting normal (zero: lit as a vertical surface)
    centre: F64  # [Q, 3] for sorting
    bias_m: F64  # [Q] subtracted from the distance when sorting (portals win)


def _box(
    n: float, e: float, yaw: float, length: float, width: float, z0: float, z1: float
) -> tuple[F64, F64, F64]:
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2.0, width / 2.0
    corners = [
        np.array([n + a * c - b * s, e + a * s + b * c])
        for a, b in ((hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw))
    ]
    faces, normals, mids = [], [], []
    centre = np.array([n, e])
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        mid = (a + b) / 2.0
        out = (mid - centre) / np.linalg.norm(mid - centre)
        faces.append(_quad(a, b, z0, z1))
        normals.append([out[0], out[1], 0.0])
        mids.append(mid)
    faces.append(np.array([[p[0], p[1], -z1] for p in corners]))
    normals.append([0.0, 0.0, -1.0])
    return np.array(faces), np.array(normals), np.array(mids)


def _build_boxes(obstacles: list[Obstacle]) -> _Boxes:
    rows: list[tuple[F64, F64, F64, float, float, F64, float]] = []
    for o in obstacles:
        if o.kind == "car":
            body_h = 0.55 * o.height_m
            f, nrm, m = _box(o.north_m, o.east_m, o.yaw_rad, o.length_m, o.width_m, 0.0, body_h)
            ctr = np.array([o.north_m, o.east_m, -o.height_m / 2])
            rows.append((f, nrm, m, body_h, o.brightness, ctr, 0.0))
            back = -0.1 * o.length_m
            cn = o.north_m + back * math.cos(o.yaw_rad)
            ce = o.east_m + back * math.sin(o.yaw_rad)
            f, nrm, m = _box(
                cn, ce, o.yaw_rad, 0.55 * o.length_m, 0.9 * o.width_m, body_h, o.height_m
            )
            rows.append((f, nrm, m, o.height_m, 0.55 * o.brightness, ctr, 1.0))
        else:
            f, nrm, m = _box(o.north_m, o.east_m, o.yaw_rad, o.length_m, o.width_m, 0.0, o.height_m)
            ctr = np.array([o.north_m, o.east_m, -o.height_m / 2])
            rows.append((f, nrm, m, o.height_m, o.brightness, ctr, 0.0))
    if not rows:
        z = np.zeros((0,))
        return _Boxes(
            np.zeros((0, 5, 4, 3)),
            np.zeros((0, 5, 3)),
            np.zeros((0, 4, 2)),
            z,
            z,
            np.zeros((0, 3)),
            z,
        )
    return _Boxes(
        np.array([r[0] for r in rows]),
        np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows]),
        np.array([r[3] for r in rows]),
        np.array([r[4] for r in rows]),
        np.array([r[5] for r in rows]),
        np.array([r[6] for r in rows]),
    )


def _build_tunnels(route: Route) -> _Statics:
    quads: list[F64] = []
    albedo: list[float] = []
    light: list[float] = []
    outer: list[float] = []
    anchor: list[F64] = []
    inner: list[F64] = []
    normal: list[F64] = []
    centre: list[F64] = []
    bias: list[float] = []

    def add(
        q: F64, alb: float, li: float, lo: float, anc: F64, inn: F64, nrm: F64, b: float = 0.0
    ) -> None:
        quads.append(q)
        albedo.append(alb)
        light.append(li)
        outer.append(lo)
        anchor.append(anc)
        inner.append(inn)
        normal.append(nrm)
        centre.append(q.mean(axis=0))
        bias.append(b)

    zero2, zero3 = np.zeros(2), np.zeros(3)
    for t in route.tunnels:
        w = route.half_width_m + t.wall_offset_m
        n_chunks = max(1, math.ceil((t.s_end_m - t.s_start_m) / _TUNNEL_CHUNK_M))
        edges = np.linspace(t.s_start_m, t.s_end_m, n_chunks + 1)
        n, e, h = route.centreline.sample(edges)
        rn, re = -np.sin(h), np.cos(h)
        left = np.stack([n - w * rn, e - w * re], axis=1)
        right = np.stack([n + w * rn, e + w * re], axis=1)
        for i in range(n_chunks):
            to_centre = np.array([rn[i], re[i]])
            # Dark on the inner side (from the road or through a portal), daylight outside.
            add(
                _quad(left[i], left[i + 1], 0.0, t.height_m),
                _WALL_ALBEDO,
                t.brightness,
                1.0,
                left[i],
                to_centre,
                zero3,
            )
            add(
                _quad(right[i], right[i + 1], 0.0, t.height_m),
                _WALL_ALBEDO,
                t.brightness,
                1.0,
                right[i],
                -to_centre,
                zero3,
            )
            z = -t.height_m
            ceil = np.array([[*left[i], z], [*right[i], z], [*right[i + 1], z], [*left[i + 1], z]])
            add(ceil, _CEILING_ALBEDO, t.brightness, t.brightness, left[i], zero2, zero3)
            s_mid = (edges[i] + edges[i + 1]) / 2.0
            if int(s_mid // _LAMP_SPACING_M) != int(edges[i] // _LAMP_SPACING_M):
                # Ceiling lamps: bright at any light level, a strong cue for progress.
                c = np.array([(n[i] + n[i + 1]) / 2, (e[i] + e[i + 1]) / 2])
                fw = np.array([math.cos(h[i]), math.sin(h[i])])
                sd = to_centre
                zl = z + 0.02
                lamp = np.array(
                    [
                        [*(c - 0.6 * fw - 0.15 * sd), zl],
                        [*(c - 0.6 * fw + 0.15 * sd), zl],
                        [*(c + 0.6 * fw + 0.15 * sd), zl],
                        [*(c + 0.6 * fw - 0.15 * sd), zl],
                    ]
                )
                add(lamp, 0.95, _LAMP_LIGHT, _LAMP_LIGHT, c, zero2, zero3, 0.01)
        for s_p, facing in ((t.s_start_m, -1.0), (t.s_end_m, 1.0)):
            p = route.pose_at(s_p)
            fw = np.array([math.cos(p.heading_rad), math.sin(p.heading_rad)])
            sd = np.array([-math.sin(p.heading_rad), math.cos(p.heading_rad)])
            c = np.array([p.north_m, p.east_m])
            wo = w + _PORTAL_MARGIN_M
            top = t.height_m + _PORTAL_TOP_M
            nrm = np.array([facing * fw[0], facing * fw[1], 0.0])
            for q in (
                _quad(c - wo * sd, c - w * sd, 0.0, top),
                _quad(c + w * sd, c + wo * sd, 0.0, top),
                _quad(c - w * sd, c + w * sd, t.height_m, top),
            ):
                add(q, _PORTAL_ALBEDO, 1.0, 1.0, c, zero2, nrm, 1.0)
    if not quads:
        return _Statics(
            np.zeros((0, 4, 3)),
            *(np.zeros((0,)),) * 3,
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros((0, 3)),
            np.zeros((0, 3)),
            np.zeros((0,)),
        )
    return _Statics(
        np.array(quads),
        np.array(albedo),
        np.array(light),
        np.array(outer),
        np.array(anchor),
        np.array(inner),
        np.array(normal),
        np.array(centre),
        np.array(bias),
    )


def _clip_near(pts_cam: F64, near: float) -> F64:
    """Sutherland-Hodgman clip of a convex polygon to z >= near."""
    out = []
    k = len(pts_cam)
    for i in range(k):
        a, b = pts_cam[i], pts_cam[(i + 1) % k]
        ia, ib = a[2] >= near, b[2] >= near
        if ia:
            out.append(a)
        if ia != ib:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


class SceneDrawer:
    """Draws a route's obstacles and tunnels into a rendered frame."""

    def __init__(self, route: Route) -> None:
        self.route = route
        obs = route.obstacles
        rnd = [o for o in obs if o.is_round]
        self._r_ne = np.array([(o.north_m, o.east_m) for o in rnd]).reshape(-1, 2)
        self._r_radius = np.array([o.radius_m for o in rnd])
        self._r_top = np.array(
            [o.height_m - (o.crown_radius_m if o.kind == "tree" else 0.0) for o in rnd]
        )
        self._r_cone = np.array([o.kind == "cone" for o in rnd], bool)
        self._r_albedo = np.array([o.brightness * (0.8 if o.kind == "tree" else 1.0) for o in rnd])
        self._r_crown = np.array([o.crown_radius_m if o.kind == "tree" else 0.0 for o in rnd])
        self._r_crown_z = np.array([o.height_m - o.crown_radius_m for o in rnd])
        self._r_crown_albedo = np.array([o.brightness for o in rnd])
        self._r_size = np.maximum(self._r_top, 2 * self._r_crown) if rnd else np.zeros(0)
        self._boxes = _build_boxes([o for o in obs if not o.is_round])
        self._box_size = (
            np.max(np.abs(self._boxes.faces[:, 4, :, :2] - self._boxes.centre[:, None, :2]), (1, 2))
            * 2
            + self._boxes.top_m
        )
        self._tunnels = _build_tunnels(route)

    def draw(self, img: NDArray[np.uint8], view: CameraView, appearance: Appearance) -> None:
        """Draw everything visible from ``view`` into ``img`` (in place)."""
        ap = appearance
        cam = view.centre
        f = float(view.K[0, 0])
        sun = ap.sun_vector()
        amb = ap.ambient
        quads: list[F64] = []  # [k, 4, 3] world
        greys: list[F64] = []
        dists: list[F64] = []
        covers: list[F64] = []  # < 1: a sub-pixel sliver, drawn with this much contrast

        # Round obstacles: billboards facing the camera.
        if len(self._r_ne):
            v = self._r_ne - cam[:2]
            d = np.hypot(v[:, 0], v[:, 1])
            keep = (d < VISIBLE_RANGE_M) & (f * self._r_size / np.maximum(d, 1e-3) > _MIN_SIZE_PX)
            idx = np.flatnonzero(keep)
            if idx.size:
                u = v[idx] / np.maximum(d[idx], 1e-6)[:, None]
                base = self._r_ne[idx]
                top = self._r_top[idx]
                # OpenCV's anti-aliased fill widens a polygon by ~1.4 px of soft edge (a
                # zero-width one still covers ~1.85 px), which would double a thin pole's
                # width: draw it 1.4 px narrower, and one thinner than a hairline as a
                # hairline of proportionally reduced contrast (see ``covers``).
                mid = np.column_stack([base, -top / 2.0])
                depth = np.maximum((mid - cam) @ view.R_cw[2], view.config.near_m)
                width_px = 2.0 * self._r_radius[idx] * f / depth
                wide = width_px >= _HAIRLINE_PX
                r_draw = np.where(wide, self._r_radius[idx] - 0.7 * depth / f, 0.0)
                side = np.stack([-u[:, 1], u[:, 0]], axis=1) * r_draw[:, None]
                cone = self._r_cone[idx]
                q = np.zeros((idx.size, 4, 3))
                q[:, 0, :2] = base - side
                q[:, 1, :2] = base + side
                q[:, 2, :2] = np.where(cone[:, None], base, base + side)
                q[:, 3, :2] = np.where(cone[:, None], base, base - side)
                q[:, 2, 2] = q[:, 3, 2] = -top
                facing = -(u @ sun[:2])
                shade = amb + (1.0 - amb) * np.clip(facing, 0.0, None)
                quads.append(q)
                greys.append(255.0 * self._r_albedo[idx] * shade)
                dists.append(d[idx] + 1e-3)  # a trunk is drawn before its own crown
                covers.append(np.where(wide, 1.0, width_px / _HAIRLINE_PX))
        # Boxes: visible side faces and the top when above it.
        nb = len(self._boxes.albedo)
        if nb:
            bx = self._boxes
            d = np.linalg.norm(bx.centre[:, :2] - cam[:2], axis=1)
            keep = (d < VISIBLE_RANGE_M) & (f * self._box_size / np.maximum(d, 1e-3) > _MIN_SIZE_PX)
            idx = np.flatnonzero(keep)
            if idx.size:
                facing = np.einsum("bkj,bkj->bk", bx.normals[idx, :4, :2], cam[:2] - bx.mids[idx])
                vis = np.concatenate([facing > 0.0, (-cam[2] > bx.top_m[idx])[:, None]], axis=1)
                bi, fi = np.nonzero(vis)
                lam = np.clip(np.einsum("kj,j->k", bx.normals[idx[bi], fi], sun), 0.0, None)
                alb = bx.albedo[idx[bi]] * np.where(fi == 4, 1.1, 1.0)
                quads.append(bx.faces[idx[bi], fi])
                greys.append(255.0 * alb * (amb + (1.0 - amb) * lam))
                dists.append(d[idx[bi]] - 1e-3 * bx.order[idx[bi]])
                covers.append(np.ones(len(bi)))
        # Tunnel pieces.
        st = self._tunnels
        if len(st.albedo):
            d = np.linalg.norm(st.centre[:, :2] - cam[:2], axis=1)
            idx = np.flatnonzero(d < VISIBLE_RANGE_M)
            if idx.size:
                side = np.einsum("kj,kj->k", cam[:2] - st.anchor[idx], st.inner_dir[idx])
                has_side = np.any(st.inner_dir[idx] != 0.0, axis=1)
                light = np.where(has_side & (side < 0.0), st.outer_light[idx], st.light[idx])
                nrm = st.normal[idx]
                lit = np.where(
                    np.any(nrm != 0.0, axis=1),
                    np.clip(nrm @ sun, 0.0, None),
                    0.5,
                )
                quads.append(st.quads[idx])
                greys.append(255.0 * st.albedo[idx] * (amb + (1.0 - amb) * lit) * light)
                dists.append(d[idx] - st.bias_m[idx])
                covers.append(np.ones(len(idx)))

        balls = self._crowns(view, f)
        if not quads and balls is None:
            return
        q_all = np.concatenate(quads) if quads else np.zeros((0, 4, 3))
        g_all = np.concatenate(greys) if greys else np.zeros(0)
        d_all = np.concatenate(dists) if dists else np.zeros(0)
        c_all = np.concatenate(covers) if covers else np.zeros(0)
        pc = (q_all - cam) @ view.R_cw.T  # [P, 4, 3] camera coordinates
        near = view.config.near_m
        z = pc[..., 2]
        front = np.any(z >= near, axis=1)
        pc, g_all, d_all, c_all = pc[front], g_all[front], d_all[front], c_all[front]
        z = pc[..., 2]
        # Haze by each face's distance.
        haze_grey = 255.0 * ap.sky_horizon
        g_all = _hazed(g_all, np.linalg.norm(pc.mean(axis=1), axis=1), ap.haze_m, haze_grey)
        whole = np.all(z >= near, axis=1)
        uv = np.zeros((*pc.shape[:2], 2))
        zz = np.where(z >= near, z, 1.0)
        uv[..., 0] = f * pc[..., 0] / zz + view.K[0, 2]
        uv[..., 1] = f * pc[..., 1] / zz + view.K[1, 2]
        h_img, w_img = img.shape
        on_image = (
            ~(
                (uv[..., 0].max(axis=1) < -1)
                | (uv[..., 0].min(axis=1) > w_img)
                | (uv[..., 1].max(axis=1) < -1)
                | (uv[..., 1].min(axis=1) > h_img)
            )
            | ~whole
        )
        shown = np.flatnonzero(on_image)
        # Plain Python values for the per-polygon loop (numpy scalars are slow there).
        items: list[tuple[float, int, int]] = list(
            zip((-d_all[shown]).tolist(), [0] * len(shown), shown.tolist(), strict=True)
        )
        if balls is not None:
            items += [(-bd, 1, j) for j, bd in enumerate(balls[0].tolist())]
        items.sort()
        fixed = np.round(np.clip(uv, -_CLAMP_PX, _CLAMP_PX) * _SCALE).astype(np.int32)
        whole_l = whole.tolist()
        grey_l = np.clip(g_all, 0.0, 255.0).tolist()
        cover_l = c_all.tolist()
        ball_l = [] if balls is None else self._ball_params(balls, ap, amb, sun, haze_grey)
        centroid = np.round(uv.mean(axis=1)).astype(int).tolist()
        for _, kind, i in items:
            if kind == 1:
                c0, r0, g0, c1, r1, g1 = ball_l[i]
                cv2.circle(img, c0, r0, (g0, g0, g0, 0.0), -1, cv2.LINE_AA, _SHIFT)
                # The sunlit upper part of the crown: a smaller, brighter disc shifted up.
                cv2.circle(img, c1, r1, (g1, g1, g1, 0.0), -1, cv2.LINE_AA, _SHIFT)
                continue
            if whole_l[i]:
                pts = fixed[i]
            else:
                clipped = _clip_near(pc[i], near)
                if len(clipped) < 3:
                    continue
                pts = np.round(
                    np.clip(view.project(clipped), -_CLAMP_PX, _CLAMP_PX) * _SCALE
                ).astype(np.int32)
            grey = grey_l[i]
            if cover_l[i] < 1.0:
                # A hairline: blend with what is behind its middle, by its true width.
                cu, cv_ = centroid[i]
                if 0 <= cv_ < h_img and 0 <= cu < w_img:
                    behind = float(img[cv_, cu])
                    grey = behind + cover_l[i] * (grey - behind)
            cv2.fillConvexPoly(img, pts, (grey, grey, grey, 0.0), cv2.LINE_AA, _SHIFT)

    def _crowns(self, view: CameraView, f: float) -> _Balls | None:
        """(sort distance, u, v, radius_px, albedo, distance) of visible tree crowns."""
        has = self._r_crown > 0
        if not has.any():
            return None
        cam = view.centre
        ctr = np.column_stack([self._r_ne[has], -self._r_crown_z[has]])
        r = self._r_crown[has]
        pc = (ctr - cam) @ view.R_cw.T
        # Sorted with everything else by horizontal distance (the crown after its trunk).
        d = np.hypot(ctr[:, 0] - cam[0], ctr[:, 1] - cam[1])
        z = pc[:, 2]
        ok = (z > 0.5 * r + view.config.near_m) & (d < VISIBLE_RANGE_M)
        if not ok.any():
            return None
        pc, d, r, z = pc[ok], d[ok], r[ok], z[ok]
        r_px = f * r / np.sqrt(np.maximum(z**2 - r**2, (0.5 * z) ** 2))
        u = f * pc[:, 0] / z + view.K[0, 2]
        v = f * pc[:, 1] / z + view.K[1, 2]
        ok2 = (np.abs(u) < _CLAMP_PX) & (np.abs(v) < _CLAMP_PX) & (r_px > _MIN_SIZE_PX)
        dist3 = np.linalg.norm(pc, axis=1)
        return d[ok2], u[ok2], v[ok2], r_px[ok2], self._r_crown_albedo[has][ok][ok2], dist3[ok2]

    @staticmethod
    def _ball_params(
        balls: _Balls, ap: Appearance, amb: float, sun: F64, haze_grey: float
    ) -> list[tuple[tuple[int, int], int, float, tuple[int, int], int, float]]:
        """Per crown: (centre, radius, grey) of the crown disc and of its sunlit top, in
        OpenCV's fixed-point units."""
        _, u, v, r_px, alb, d = balls
        lit = amb + (1.0 - amb) * max(0.0, -float(sun[2]))
        base = _hazed(255.0 * alb * (amb + (1.0 - amb) * 0.35), d, ap.haze_m, haze_grey)
        top = _hazed(255.0 * alb * lit, d, ap.haze_m, haze_grey)
        # OpenCV's anti-aliasing grows a disc by ~0.7 px; take it off the radius.
        r_draw = np.maximum(r_px - 0.7, 0.0)
        cu = np.round(u * _SCALE).astype(int).tolist()
        cv_ = np.round(v * _SCALE).astype(int).tolist()
        up = np.round((v - 0.3 * r_px) * _SCALE).astype(int).tolist()
        rr = np.round(r_draw * _SCALE).astype(int).tolist()
        rt = np.round(0.65 * r_draw * _SCALE).astype(int).tolist()
        b_l = np.clip(base, 0, 255).tolist()
        t_l = np.clip(top, 0, 255).tolist()
        return [
            ((cu[i], cv_[i]), rr[i], b_l[i], (cu[i], up[i]), rt[i], t_l[i]) for i in range(len(cu))
        ]


def _hazed(grey: F64, dist: F64, haze_m: float, haze_grey: float) -> F64:
    if not math.isfinite(haze_m):
        return grey
    w = 1.0 - np.exp(-dist / haze_m)
    return grey + w * (haze_grey - grey)
