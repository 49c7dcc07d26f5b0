"""Procedural ground textures: seeded, periodic, with a mip pyramid.

Each :class:`~sim.world.route.TextureSpec` becomes a periodic detail field (1024 x 1024
texels of 4 cm, so it repeats every 41 m) shaped in the frequency domain by the kind's
recipe, plus a coarse periodic "patch" field for large, low-contrast variation (wear,
moisture, mowing). Coarser pyramid levels are exact 2x2 box averages, so a far-away
texture has the mean and the reduced contrast it should have instead of aliasing.
Features that must follow the road (concrete joints, lane markings, tyre tracks) are not
here: :mod:`sim.world.raster` draws them from road coordinates.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from sim.world.route import TextureSpec

FloatArray = NDArray[np.floating[Any]]

BASE_TEXEL_M = 0.04
DETAIL_PX = 1024
PATCH_PX = 64
_PATCH_STRIDE = 4


class _Spectrum:
    """One white-noise field in the frequency domain; band-passed views of it are
    independent where their frequency bands do not overlap."""

    def __init__(self, rng: np.random.Generator, n: int, texel_m: float) -> None:
        self.n = n
        white = rng.standard_normal((n, n), dtype=np.float32)
        self.spec = np.fft.rfft2(white)
        self.fy = np.fft.fftfreq(n, d=texel_m).astype(np.float32)[:, None]
        self.fx = np.fft.rfftfreq(n, d=texel_m).astype(np.float32)[None, :]
        self._rng = rng

    def band(self, scale_m: float, aniso: float = 1.0, width: float = 0.6) -> NDArray[np.float32]:
        """Periodic noise whose features are about ``scale_m`` across (unit variance).

        ``aniso`` > 1 stretches features along the east axis (waves, ripples).
        """
        f = np.sqrt((self.fx / aniso) ** 2 + self.fy**2)
        f0 = 1.0 / (2.0 * scale_m)
        # Log-normal band around f0: smooth in log-frequency, no ringing.
        lg = np.log(np.maximum(f, 1e-6) / f0)
        shape = np.exp(-0.5 * (lg / width) ** 2)
        shape[0, 0] = 0.0
        field = np.fft.irfft2(self.spec * shape, s=(self.n, self.n))
        sd = float(field.std())
        return (field / sd if sd > 0 else field).astype(np.float32)

    def speckle(self, density: float) -> NDArray[np.float32]:
        """Sparse +-1 texels (aggregate stones, glints), zero elsewhere."""
        u = self._rng.random((self.n, self.n), dtype=np.float32)
        s = np.zeros((self.n, self.n), np.float32)
        s[u < density / 2] = -1.0
        s[u > 1.0 - density / 2] = 1.0
        return s


@functools.lru_cache(maxsize=32)
def _detail_z(kind: str, grain_m: float, seed: int) -> NDArray[np.float32]:
    """Zero-mean, unit-variance detail field of the kind's look (read-only, cached: route
    variants that differ only in brightness or contrast share it)."""
    rng = np.random.default_rng([seed, *kind.encode()])
    sp = _Spectrum(rng, DETAIL_PX, BASE_TEXEL_M)
    g = max(grain_m, BASE_TEXEL_M)
    if kind == "asphalt":
        z = 0.8 * sp.band(g) + 0.5 * sp.band(12 * g) + 0.6 * sp.speckle(0.04)
    elif kind == "concrete":
        z = 0.6 * sp.band(g) + 0.8 * sp.band(15 * g)
    elif kind == "grass":
        z = 0.7 * sp.band(g) + 1.0 * sp.band(3 * g) + 0.6 * sp.band(12 * g, width=0.8)
    elif kind == "gravel":
        z = 1.0 * sp.band(g, width=0.4) + 0.7 * sp.speckle(0.08)
    elif kind == "sand":
        ripples = sp.band(3 * g, aniso=6.0, width=0.3)
        z = 0.5 * sp.band(g) + 0.8 * ripples + 0.5 * sp.band(40 * g)
    elif kind == "soil":
        z = 0.6 * sp.band(g) + 1.0 * sp.band(4 * g) + 0.5 * sp.speckle(0.02)
    elif kind == "water":
        waves = sp.band(g, aniso=4.0, width=0.4)
        glints = np.maximum(sp.band(g / 3.0, aniso=3.0), 2.2) - 2.2
        z = 0.9 * waves + 0.4 * sp.band(8 * g) + 2.0 * glints
    else:  # pragma: no cover - the loader only admits known kinds
        raise ValueError(f"unknown texture kind {kind!r}")
    z -= z.mean()
    sd = float(z.std())
    out = (z / sd if sd > 0 else z).astype(np.float32)
    out.flags.writeable = False
    return out


def _patch_z(seed: int, kind: str) -> NDArray[np.float32]:
    rng = np.random.default_rng([seed, 99, *kind.encode()])
    return _Spectrum(rng, PATCH_PX, 1.0).band(2.0, width=0.7)


@dataclass(frozen=True)
class Texture:
    """A synthesised texture: detail pyramid (uint8) and a coarse patch field."""

    spec: TextureSpec
    pyramid: tuple[NDArray[np.uint8], ...]  # level k: DETAIL_PX / 2^k square, texel 4 cm * 2^k
    patch: NDArray[np.float32]  # PATCH_PX square, multiplicative (mean 1), cell patch_m / 2
    mean: float  # mean grey level 0..255

    def detail(self, level: int, row0: int, col0: int, rows: int, cols: int) -> NDArray[np.uint8]:
        """The detail texels of ``level`` for a tile whose top-left texel index is
        (row0, col0) in world texel coordinates (periodic)."""
        tex = self.pyramid[min(level, len(self.pyramid) - 1)]
        n = tex.shape[0]
        r, c = row0 % n, col0 % n
        if r + rows <= n and c + cols <= n:
            return tex[r : r + rows, c : c + cols]
        ri = (r + np.arange(rows)) % n
        ci = (c + np.arange(cols)) % n
        return np.take(np.take(tex, ri, axis=0), ci, axis=1)

    def patch_factor(
        self, north0_m: float, east0_m: float, texel_m: float, rows: int, cols: int
    ) -> NDArray[np.float32]:
        """Multiplicative large-scale variation over a tile (north0, east0 = the top-left
        texel centre; rows go south)."""
        cell = self.spec.patch_m / 2.0
        period = PATCH_PX * cell
        # The field is smooth: sample it at every 4th texel (block centres) and let
        # resize interpolate. Offsets are reduced modulo the period so OpenCV's
        # fixed-point maths stays exact.
        q = _PATCH_STRIDE
        x0 = ((east0_m + (q - 1) / 2.0 * texel_m) % period) / cell
        y0 = ((-north0_m + (q - 1) / 2.0 * texel_m) % period) / cell
        k = q * texel_m / cell
        m = np.array([[k, 0.0, x0], [0.0, k, y0]], np.float64)
        coarse = cv2.warpAffine(
            self.patch,
            m,
            (cols // q, rows // q),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_WRAP,
        )
        out = cv2.resize(coarse, (cols, rows), interpolation=cv2.INTER_LINEAR)
        return np.asarray(out, np.float32)


def synthesise(spec: TextureSpec, seed: int, levels: int) -> Texture:
    """The texture of ``spec`` for ``seed`` (same inputs, same texels)."""
    z = _detail_z(spec.kind, spec.grain_m, seed)
    base = 255.0 * spec.brightness
    amp = spec.variation * 255.0 * 0.5
    level0 = np.clip(base + amp * z, 0, 255).astype(np.float32)
    pyr = [level0]
    for _ in range(1, levels):
        prev = pyr[-1]
        if prev.shape[0] <= 4:
            break
        half = (prev.shape[1] // 2, prev.shape[0] // 2)
        pyr.append(np.asarray(cv2.resize(prev, half, interpolation=cv2.INTER_AREA), np.float32))
    patch_z = _patch_z(seed, spec.kind)
    patch = (1.0 + 0.6 * spec.variation * np.clip(patch_z, -2.5, 2.5)).astype(np.float32)
    mean = float(level0.mean())
    return Texture(
        spec,
        tuple(np.round(p).astype(np.uint8) for p in pyr),
        patch,
        mean,
    )


def concrete_joints(
    s_m: FloatArray,
    l_m: FloatArray,
    spacing_m: float,
    texel_m: float,
    width_m: float = 0.02,
) -> NDArray[np.float32]:
    """Coverage (0..1) of slab joints laid along the road every ``spacing_m``."""
    if spacing_m <= 0:
        return np.zeros_like(s_m)
    cov_s = _periodic_line(s_m, spacing_m, width_m, texel_m)
    cov_l = _periodic_line(l_m, spacing_m, width_m, texel_m)
    return np.maximum(cov_s, cov_l)


def _periodic_line(x: FloatArray, period: float, width: float, texel: float) -> NDArray[np.float32]:
    """Box-filtered coverage of lines of ``width`` at every multiple of ``period``."""
    d = np.abs((x + period / 2.0) % period - period / 2.0)
    return line_coverage(d, width, texel)


def line_coverage(dist: FloatArray, width: float, texel: float) -> NDArray[np.float32]:
    """Fraction of a texel of size ``texel`` (centred at distance ``dist`` from a line's
    axis) that the line of ``width`` covers: a 1-D box filter, exact for any width."""
    half_t, half_w = texel / 2.0, width / 2.0
    lo = np.maximum(dist - half_t, -half_w)
    hi = np.minimum(dist + half_t, half_w)
    return np.clip((hi - lo) / texel, 0.0, 1.0).astype(np.float32)


def edge_coverage(inside_dist: FloatArray, texel: float) -> NDArray[np.float32]:
    """Coverage of a half-plane by a texel whose centre lies ``inside_dist`` inside it."""
    return np.clip(inside_dist / texel + 0.5, 0.0, 1.0).astype(np.float32)


def levels_for(texel_m: float) -> int:
    """Pyramid levels down to a texel of ``texel_m``."""
    return max(1, round(math.log2(texel_m / BASE_TEXEL_M)) + 1)
