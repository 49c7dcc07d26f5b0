"""The ground as a stack of top-down maps around the drone, one per level of detail.

Level k has pixels of ``4 cm * 2**k`` and is kept as a window of 5 x 5 tiles (256 px
each) centred on the tile under the drone, so whatever is within two tiles of the drone
(20 m at level 0, 650 m at level 5) can be sampled. A window's tiles are filled only
where a frame samples them; tiles are rasterised on demand and kept
in a bounded LRU cache per level, so memory stays bounded on any route length and a
flight that comes back does not re-rasterise.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.world.raster import TILE_PX, RouteRaster, level_texel_m
from sim.world.route import Route

WINDOW_TILES = 5
LEVELS = 6


@dataclass(frozen=True)
class Window:
    """A level's map window: ``image`` pixel (x, y) is global pixel (C0 + x, R0 + y)."""

    level: int
    texel_m: float
    image: NDArray[np.uint8]
    row0: int
    col0: int
    centre_tile: tuple[int, int]
    filled: NDArray[np.bool_]  # [WINDOW_TILES, WINDOW_TILES]: which tiles hold content

    @property
    def margin_m(self) -> float:
        """Distance from any point of the centre tile to the window's edge (at least)."""
        return (WINDOW_TILES // 2) * TILE_PX * self.texel_m

    def world_to_px(self) -> NDArray[np.float64]:
        """3x3 affine: (north, east, 1) -> (x, y, 1) in this window's image."""
        p = self.texel_m
        return np.array(
            [
                [0.0, 1.0 / p, -0.5 - self.col0],
                [-1.0 / p, 0.0, -0.5 - self.row0],
                [0.0, 0.0, 1.0],
            ]
        )


class GroundMap:
    """Windows of a route's ground map at every level of detail, rasterised lazily."""

    def __init__(
        self,
        route: Route,
        texture_seed: int = 0,
        levels: int = LEVELS,
        cache_tiles_per_level: int = 64,
    ) -> None:
        ring = (WINDOW_TILES + 2) ** 2
        if cache_tiles_per_level < ring:
            raise ValueError(f"the tile cache must hold a window and its ring ({ring} tiles)")
        self.raster = RouteRaster(route, texture_seed, levels)
        self.levels = levels
        self._cache: list[OrderedDict[tuple[int, int], NDArray[np.uint8]]] = [
            OrderedDict() for _ in range(levels)
        ]
        self._cap = cache_tiles_per_level
        self._windows: list[Window | None] = [None] * levels
        self.tiles_rasterised = 0

    @staticmethod
    def tile_of(level: int, north_m: float, east_m: float) -> tuple[int, int]:
        size = TILE_PX * level_texel_m(level)
        return math.floor(-north_m / size), math.floor(east_m / size)

    def tile(self, level: int, ti: int, tj: int) -> NDArray[np.uint8]:
        cache = self._cache[level]
        key = (ti, tj)
        t = cache.get(key)
        if t is None:
            t = self.raster.tile(level, ti, tj)
            self.tiles_rasterised += 1
            cache[key] = t
            while len(cache) > self._cap:
                cache.popitem(last=False)
        else:
            cache.move_to_end(key)
        return t

    def window(self, level: int, north_m: float, east_m: float) -> Window:
        """The window of ``level`` whose centre tile holds (north, east).

        Its tiles are filled lazily: call :meth:`fill` for the part a frame samples.
        """
        ti, tj = self.tile_of(level, north_m, east_m)
        w = self._windows[level]
        if w is not None and w.centre_tile == (ti, tj):
            return w
        half = WINDOW_TILES // 2
        img = (
            w.image
            if w is not None
            else np.empty((WINDOW_TILES * TILE_PX, WINDOW_TILES * TILE_PX), np.uint8)
        )
        w = Window(
            level,
            level_texel_m(level),
            img,
            (ti - half) * TILE_PX,
            (tj - half) * TILE_PX,
            (ti, tj),
            np.zeros((WINDOW_TILES, WINDOW_TILES), bool),
        )
        self._windows[level] = w
        return w

    def fill(self, w: Window, x0: float, y0: float, x1: float, y1: float) -> None:
        """Make sure the window's pixels in [x0, x1] x [y0, y1] (image coordinates,
        clipped to the window) hold their tiles."""
        n = WINDOW_TILES
        a0 = min(max(math.floor(y0 / TILE_PX), 0), n - 1)
        a1 = min(max(math.floor(y1 / TILE_PX), 0), n - 1)
        b0 = min(max(math.floor(x0 / TILE_PX), 0), n - 1)
        b1 = min(max(math.floor(x1 / TILE_PX), 0), n - 1)
        if w.filled[a0 : a1 + 1, b0 : b1 + 1].all():
            return
        ti0, tj0 = w.row0 // TILE_PX, w.col0 // TILE_PX
        for a in range(a0, a1 + 1):
            for b in range(b0, b1 + 1):
                if not w.filled[a, b]:
                    w.image[a * TILE_PX : (a + 1) * TILE_PX, b * TILE_PX : (b + 1) * TILE_PX] = (
                        self.tile(w.level, ti0 + a, tj0 + b)
                    )
                    w.filled[a, b] = True

    def missing_tiles(
        self, north_m: float, east_m: float, heading_rad: float
    ) -> list[tuple[int, int, int]]:
        """(level, ti, tj) of tiles the windows will need soon and the cache lacks: the
        current windows and the ring around them, nearest the way ahead first."""
        half = WINDOW_TILES // 2 + 1
        out: list[tuple[float, int, int, int]] = []
        for level in range(self.levels):
            size = TILE_PX * level_texel_m(level)
            ti, tj = self.tile_of(level, north_m, east_m)
            # A point a tile ahead: the window moves that way next.
            an = north_m + size * math.cos(heading_rad)
            ae = east_m + size * math.sin(heading_rad)
            cache = self._cache[level]
            for a in range(ti - half, ti + half + 1):
                for b in range(tj - half, tj + half + 1):
                    if (a, b) in cache:
                        continue
                    cn, ce = -(a + 0.5) * size, (b + 0.5) * size
                    behind = (cn - north_m) * math.cos(heading_rad) + (ce - east_m) * math.sin(
                        heading_rad
                    )
                    if behind < -size:  # a forward camera will not look there soon
                        continue
                    out.append((math.hypot(cn - an, ce - ae) / size, level, a, b))
        out.sort()
        return [(lv, a, b) for _, lv, a, b in out]

    def prefetch(self, north_m: float, east_m: float, heading_rad: float, budget: int) -> int:
        """Rasterise up to ``budget`` tiles the drone will need soon (see
        :meth:`missing_tiles`); returns how many it did. Call it in idle time so a window
        shift does not stall a frame."""
        todo = self.missing_tiles(north_m, east_m, heading_rad)[: max(budget, 0)]
        for level, a, b in todo:
            self.tile(level, a, b)
        return len(todo)

    def full_map(self, level: int) -> tuple[NDArray[np.uint8], int, int]:
        """The whole route at ``level`` (for plots and docs): image, row0, col0."""
        cl = self.raster.route.centreline
        ne = cl.sample_ne(np.linspace(0.0, cl.length_m, 400))
        ext = self.raster.extent_m
        size = TILE_PX * level_texel_m(level)
        t0 = math.floor(-(ne[:, 0].max() + ext) / size), math.floor((ne[:, 1].min() - ext) / size)
        t1 = math.floor(-(ne[:, 0].min() - ext) / size), math.floor((ne[:, 1].max() + ext) / size)
        rows = []
        for ti in range(t0[0], t1[0] + 1):
            rows.append(np.hstack([self.tile(level, ti, tj) for tj in range(t0[1], t1[1] + 1)]))
        return np.vstack(rows), t0[0] * TILE_PX, t0[1] * TILE_PX
