"""The camera renderer: what the drone's camera sees at a pose, as grayscale uint8.

Pure: no clock, no IO; the same (route, camera, seeds, pose, appearance, frame seed)
always gives the same image. The caches inside (map tiles and windows) only save work.

How (see ``docs/world.md``): the flat ground seen by a pinhole camera is a homography of
a top-down map, so the ground is ``cv2.warpPerspective`` of the map windows of
:mod:`sim.world.groundmap`, one horizontal band of rows per level of detail (the level
whose texel matches the rows' ground footprint, as mip-mapping does: no aliasing of thin
lines or textures far away). Sky and distance haze are one blend with a smooth weight
image; obstacles and tunnels are drawn over it far to near; then the camera's response
curve, blur and noise.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from a3d.errors import InputError
from sim.world.appearance import Appearance
from sim.world.camera import CameraConfig, CameraView, DronePose
from sim.world.groundmap import LEVELS, GroundMap, Window
from sim.world.raster import level_texel_m
from sim.world.route import Route
from sim.world.scene import SceneDrawer

U8 = NDArray[np.uint8]
F64 = NDArray[np.float64]

# Columns of the sky/haze weight grid (rows are exact): the weights are smooth along a
# row, and a coarse grid keeps the per-frame cost low.
_HAZE_COLS = 16
# How much coarser the along-view footprint may be than the texel before a coarser
# level is chosen (the ground is foreshortened; choosing by the larger footprint alone
# would blur lane markings long before they are too thin to see).
MAX_ANISOTROPY = 4.0
_NOISE_SIGMA = 32.0


class Renderer:
    """Renders one route through one camera.

    ``texture_seed`` fixes the ground's texture noise; ``noise_seed`` the sensor-noise
    bank (a frame picks its noise with ``frame_seed``).
    """

    def __init__(
        self,
        route: Route,
        camera: CameraConfig | None = None,
        texture_seed: int = 0,
        noise_seed: int = 0,
        cache_tiles_per_level: int = 64,
    ) -> None:
        self.route = route
        self.camera = camera or CameraConfig()
        self.ground = GroundMap(route, texture_seed, LEVELS, cache_tiles_per_level)
        self.scene = SceneDrawer(route)
        h, w = self.camera.height_px, self.camera.width_px
        rng = np.random.default_rng([noise_seed, 7])
        self._noise = np.clip(rng.normal(128.0, _NOISE_SIGMA, (2 * h, 2 * w)), 0, 255).astype(
            np.uint8
        )
        self._rows = np.arange(h, dtype=np.float64)
        self._rows32 = self._rows.astype(np.float32)
        # Sample columns at the centres cv2.resize maps them to, so the edges are exact.
        step = w / _HAZE_COLS
        self._haze_u = ((np.arange(_HAZE_COLS) + 0.5) * step - 0.5).astype(np.float32)
        self._max_range_m = 0.9 * (2 * 256 * level_texel_m(LEVELS - 1))

    # -- public ------------------------------------------------------------------------
    def render(
        self,
        pose: DronePose,
        appearance: Appearance | None = None,
        frame_seed: int = 0,
        out: U8 | None = None,
    ) -> U8:
        """The grayscale frame [H, W] seen from ``pose``."""
        ap = appearance or Appearance()
        cfg = self.camera
        h, w = cfg.height_px, cfg.width_px
        if out is None:
            out = np.empty((h, w), np.uint8)
        elif out.shape != (h, w) or out.dtype != np.uint8 or not out.flags.c_contiguous:
            raise InputError(f"render out=: expected a C-contiguous uint8 [{h}, {w}] array")
        if not all(
            math.isfinite(x)
            for x in (
                pose.north_m,
                pose.east_m,
                pose.down_m,
                pose.yaw_rad,
                pose.pitch_rad,
                pose.roll_rad,
            )
        ):
            raise InputError(f"render: pose has a non-finite value: {pose}")
        view = CameraView.from_pose(cfg, pose)
        if view.height_above_ground_m <= 0.01:
            raise InputError(
                f"render: the camera is at or below the ground (altitude {pose.altitude_m} m)"
            )
        self._ground(out, view)
        self._sky_and_haze(out, view, ap)
        self.scene.draw(out, view, ap)
        self._camera_response(out, ap, frame_seed)
        return out

    def prefetch(self, pose: DronePose, budget_tiles: int = 1) -> int:
        """Rasterise up to ``budget_tiles`` map tiles this pose will need soon; a
        real-time caller spends its idle time here so frames never wait for the map."""
        return self.ground.prefetch(pose.north_m, pose.east_m, pose.yaw_rad, budget_tiles)

    # -- ground ------------------------------------------------------------------------
    def row_levels(self, view: CameraView) -> NDArray[np.int64]:
        """Level of detail per image row (-1: no ground in that row)."""
        cfg = self.camera
        w = cfg.width_px
        hgt = view.height_above_ground_m
        c = view.centre
        v = self._rows
        us = (0.0, cfg.cx, w - 1.0)
        # Ground points under three columns and one pixel right/down of the centre one.
        pts = []
        for du, dv, u in (
            (0, 0, us[0]),
            (0, 0, us[1]),
            (0, 0, us[2]),
            (1, 0, us[1]),
            (0, 1, us[1]),
        ):
            d = view.rays(np.full_like(v, u + du), v + dv)
            down = d[:, 2]
            # Rays at or above the horizon get a huge but finite range (no inf * 0).
            t = hgt / np.maximum(down, 1e-9)
            pts.append((c[0] + t * d[:, 0], c[1] + t * d[:, 1], down > 1e-9))
        has_ground = pts[0][2] | pts[1][2] | pts[2][2]
        with np.errstate(invalid="ignore"):
            fp_u = np.hypot(pts[3][0] - pts[1][0], pts[3][1] - pts[1][1])
            fp_v = np.hypot(pts[4][0] - pts[1][0], pts[4][1] - pts[1][1])
            fp = np.maximum(fp_u, fp_v / MAX_ANISOTROPY)
            fp = np.where(np.isfinite(fp), fp, np.inf)
            level = np.floor(np.log2(np.maximum(fp, 1e-9) / level_texel_m(0)))
            reach = np.zeros_like(v)
            for pn, pe, ok in pts[:3]:
                dist = np.where(ok, np.hypot(pn - c[0], pe - c[1]), 0.0)
                reach = np.maximum(reach, dist)
        level = np.clip(np.nan_to_num(level, nan=LEVELS - 1, posinf=LEVELS - 1), 0, LEVELS - 1)
        # A level's window reaches at least margin_m around the drone; farther rows need
        # a coarser level (whose window reaches 2x farther).
        for k in range(LEVELS - 1):
            margin = 2 * 256 * level_texel_m(k) - 1.0
            level = np.where((level == k) & (reach > margin), k + 1, level)
        return np.where(has_ground, level, -1).astype(np.int64)

    def _ground(self, out: U8, view: CameraView) -> None:
        levels = self.row_levels(view)
        h_img = view.ground_to_image()
        try:
            img_to_ground = np.linalg.inv(h_img)
        except np.linalg.LinAlgError:
            out[:] = 0
            return
        c = view.centre
        r = 0
        h = out.shape[0]
        while r < h:
            k = int(levels[r])
            r1 = r + 1
            while r1 < h and levels[r1] == k:
                r1 += 1
            if k < 0:
                out[r:r1] = 0  # sky: the sky blend paints it
            else:
                win = self.ground.window(k, float(c[0]), float(c[1]))
                m = win.world_to_px() @ img_to_ground
                self._fill_band(win, m, r, r1 - 1, out.shape[1])
                shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, float(r)], [0.0, 0.0, 1.0]])
                cv2.warpPerspective(
                    win.image,
                    m @ shift,
                    (out.shape[1], r1 - r),
                    dst=out[r:r1],
                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                    borderMode=cv2.BORDER_CONSTANT,
                    borderValue=round(self.ground.raster.background_mean),
                )
            r = r1

    def _fill_band(self, win: Window, m: F64, r0: int, r1: int, width: int) -> None:
        """Fill the window tiles that rows r0..r1 sample (their corners' bounding box)."""
        cols = (0.0, (width - 1) / 2.0, width - 1.0)
        pts = np.array([(u, v, 1.0) for v in (r0 - 0.5, r1 + 0.5) for u in cols]) @ m.T
        wgt = pts[:, 2]
        if np.any(wgt <= 0.0):  # part of the band is at or above the horizon: anywhere
            self.ground.fill(win, -1e9, -1e9, 1e9, 1e9)
            return
        x, y = pts[:, 0] / wgt, pts[:, 1] / wgt
        self.ground.fill(win, x.min() - 2, y.min() - 2, x.max() + 2, y.max() + 2)

    # -- sky, haze -----------------------------------------------------------------------
    def _sky_and_haze(self, out: U8, view: CameraView, ap: Appearance) -> None:
        # Ray directions are linear in (u, v): d = a u + b v + c, so the grid is a sum of
        # a row term and a column term (float32, no matrix product per point).
        f, cx, cy = view.K[0, 0], view.K[0, 2], view.K[1, 2]
        rt = view.R_cw  # d_world = R_cw^T d_cam: rows of R_cw are camera axes in NED
        a, b = rt[0] / f, rt[1] / f
        c = rt[2] - cx * a - cy * b
        u = self._haze_u
        v = self._rows32
        d = [
            (np.float32(a[k]) * u)[None, :] + (np.float32(b[k]) * v + np.float32(c[k]))[:, None]
            for k in range(3)
        ]
        norm = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        down = d[2] / norm  # sine of the angle below the horizon
        hgt = np.float32(view.height_above_ground_m)
        ground = down > 1e-6
        dist = hgt / np.maximum(down, np.float32(1e-6))
        if math.isfinite(ap.haze_m):
            w = 1.0 - np.exp(dist * np.float32(-1.0 / ap.haze_m))
        else:
            w = np.zeros_like(dist)
        # Fade the ground out before the coarsest map window ends.
        r0 = np.float32(0.8 * self._max_range_m)
        fade = np.clip((dist - r0) * np.float32(1.0 / (0.2 * self._max_range_m)), 0.0, 1.0)
        w = np.where(ground, np.maximum(w, fade), np.float32(1.0))
        elev = np.sqrt(np.clip(-down, 0.0, 1.0))
        sky = np.float32(ap.sky_horizon) + np.float32(ap.sky_zenith - ap.sky_horizon) * elev
        colour = np.clip(np.float32(255.0) * sky, 0, 255).astype(np.uint8)
        hh, ww = out.shape
        w_full = cv2.resize(w, (ww, hh), interpolation=cv2.INTER_LINEAR)
        c_full = cv2.resize(colour, (ww, hh), interpolation=cv2.INTER_LINEAR)
        cv2.blendLinear(out, c_full, 1.0 - w_full, w_full, dst=out)

    # -- camera --------------------------------------------------------------------------
    def _camera_response(self, out: U8, ap: Appearance, frame_seed: int) -> None:
        exposure = ap.exposure_for(float(cv2.mean(out)[0])) if ap.auto_exposure > 0 else 1.0
        if not (ap.gain == 1.0 and ap.gamma == 1.0 and ap.contrast == 1.0 and exposure == 1.0):
            cv2.LUT(out, ap.response_lut(exposure), dst=out)
        sigma = ap.blur_px * out.shape[1] / 448.0
        if sigma >= 0.25:
            cv2.GaussianBlur(out, (0, 0), sigma, dst=out)
        if ap.noise > 0.0:
            rng = np.random.default_rng([frame_seed, 11])
            h, w = out.shape
            y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
            crop = self._noise[y : y + h, x : x + w]
            a = ap.noise / _NOISE_SIGMA
            cv2.addWeighted(out, 1.0, crop, a, -128.0 * a, dst=out)


def render_once(route: Route, pose: DronePose, camera: CameraConfig | None = None) -> U8:
    """One frame with default settings (convenience; a Renderer reuses its map)."""
    return Renderer(route, camera).render(pose)
