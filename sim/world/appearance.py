"""How a frame looks beyond the geometry: light, sky, haze, camera response and noise.

:class:`Appearance` is applied per frame at almost no cost (a look-up table, a blur and a
noise image); the ground textures themselves vary per route variant
(:func:`vary_textures`), because changing them means rasterising the map again.
``Appearance.sample(rng)`` draws a random look for training data; ``Appearance()`` is a
clear, mildly hazy day and ``Appearance.plain()`` has no haze, blur or noise (tests).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from a3d.errors import ConfigError
from sim.world.route import Route, TextureSpec

MAX_STRENGTH = 1.5


@dataclass(frozen=True)
class Appearance:
    gain: float = 1.0  # scene illumination (multiplies radiance before the response curve)
    contrast: float = 1.0  # response slope around mid-grey
    gamma: float = 1.0  # response exponent (< 1 brightens shadows)
    sky_horizon: float = 0.82  # sky brightness at the horizon, 0..1 (also the haze colour)
    sky_zenith: float = 0.62  # sky brightness straight up
    haze_m: float = 150.0  # distance over which haze reaches 63 %; inf = none
    sun_azimuth_rad: float = 2.4  # light direction for obstacle faces (0 = from the north)
    sun_elevation_rad: float = 0.8
    ambient: float = 0.55  # fraction of light that is not directional
    blur_px: float = 0.0  # Gaussian blur sigma at 448 px (scaled with resolution)
    noise: float = 0.0  # sensor noise sigma in grey levels
    auto_exposure: float = 0.0  # 0 = fixed exposure; 1 = fully normalise mean brightness
    exposure_target: float = 0.45  # the mean brightness auto exposure steers towards

    @staticmethod
    def plain() -> Appearance:
        """No haze, blur, noise or response curve: what geometry tests want."""
        return Appearance(haze_m=math.inf, blur_px=0.0, noise=0.0)

    @staticmethod
    def sample(rng: np.random.Generator, strength: float = 1.0) -> Appearance:
        """A random but plausible daylight look; ``strength`` 0 gives the default.

        Up to 1 the spreads grow with ``strength`` (at 1: gain 0.65-1.35, haze 40-600 m,
        blur 0-1.3 px, noise 0-6 grey levels, ...); above it, up to
        :data:`MAX_STRENGTH`, they keep growing (at 1.5: gain 0.47-1.53, haze 20-1200 m,
        blur 0-2 px, noise 0-9) for training frames that span more than the test looks.
        The draws are the same for every strength, so a seed gives the same look shape.
        """
        k = float(np.clip(strength, 0.0, MAX_STRENGTH))

        def around(
            centre: float, spread: float, lo: float = -math.inf, hi: float = math.inf
        ) -> float:
            return float(np.clip(centre + k * float(rng.uniform(-spread, spread)), lo, hi))

        widen = math.log(4.0) * max(k - 1.0, 0.0)
        log_haze = rng.uniform(np.log(40.0) - widen, np.log(600.0) + widen)
        haze = float(np.exp(log_haze)) if k > 0 else 150.0
        return Appearance(
            gain=around(1.0, 0.35),
            contrast=around(1.0, 0.3),
            gamma=around(1.0, 0.25),
            sky_horizon=around(0.82, 0.12, 0.0, 1.0),
            sky_zenith=around(0.62, 0.2, 0.0, 1.0),
            haze_m=haze if k > 0 else 150.0,
            sun_azimuth_rad=float(rng.uniform(0.0, 2.0 * math.pi)) if k > 0 else 2.4,
            sun_elevation_rad=around(0.8, 0.5, 0.05, 1.55),
            ambient=around(0.55, 0.2, 0.0, 1.0),
            blur_px=k * float(rng.uniform(0.0, 1.3)),
            noise=k * float(rng.uniform(0.0, 6.0)),
            auto_exposure=min(k * float(rng.uniform(0.0, 0.8)), 1.0),
            exposure_target=around(0.45, 0.08),
        )

    def response_lut(self, exposure: float = 1.0) -> NDArray[np.uint8]:
        """Grey level in -> grey level out (gain, exposure, gamma, contrast, clipping)."""
        x = np.arange(256, dtype=np.float64) / 255.0
        y = np.clip(x * self.gain * exposure, 0.0, None) ** self.gamma
        y = 0.5 + self.contrast * (y - 0.5)
        return np.clip(np.round(255.0 * y), 0, 255).astype(np.uint8)

    def exposure_for(self, mean_grey: float) -> float:
        """Exposure multiplier that moves a frame's mean towards the target."""
        if self.auto_exposure <= 0.0 or mean_grey <= 1.0:
            return 1.0
        lit = mean_grey / 255.0 * self.gain
        full = self.exposure_target / max(lit, 1e-3)
        return float(np.clip(full**self.auto_exposure, 0.25, 4.0))

    def sun_vector(self) -> NDArray[np.float64]:
        """Unit vector towards the sun in NED."""
        ce = math.cos(self.sun_elevation_rad)
        return np.array(
            [
                ce * math.cos(self.sun_azimuth_rad),
                ce * math.sin(self.sun_azimuth_rad),
                -math.sin(self.sun_elevation_rad),
            ]
        )


APPEARANCE_NAMES: tuple[str, ...] = ("default", "plain", "random")


def named_appearance(name: str, seed: int = 0) -> Appearance:
    """The look called ``name`` (``a3d hil camera --appearance NAME --seed SEED``):
    ``default`` (a clear day), ``plain`` (no haze, blur or noise) or ``random`` (drawn
    from ``seed``). Post-flight ground truth rebuilds the camera's frames with this."""
    if name == "plain":
        return Appearance.plain()
    if name == "random":
        return Appearance.sample(np.random.default_rng([seed, 8]))
    if name == "default":
        return Appearance()
    raise ConfigError(f"unknown appearance {name!r}; known: {', '.join(APPEARANCE_NAMES)}")


def _vary(spec: TextureSpec, rng: np.random.Generator, k: float) -> TextureSpec:
    return dataclasses.replace(
        spec,
        brightness=float(np.clip(spec.brightness * (1 + k * rng.uniform(-0.3, 0.3)), 0.05, 0.95)),
        variation=float(np.clip(spec.variation * (1 + k * rng.uniform(-0.5, 0.6)), 0.0, 0.6)),
        grain_m=float(spec.grain_m * (1 + k * rng.uniform(-0.3, 0.5))),
        patch_m=float(spec.patch_m * (1 + k * rng.uniform(-0.4, 0.8))),
    )


def vary_textures(route: Route, rng: np.random.Generator, strength: float = 1.0) -> Route:
    """A copy of ``route`` with every texture's brightness, contrast and scale perturbed,
    and the markings' brightness (wear). Geometry and obstacles are unchanged."""
    k = float(np.clip(strength, 0.0, 1.0))
    m = route.markings
    wear = float(np.clip(1 - k * rng.uniform(0.0, 0.35), 0.3, 1.0))
    markings = dataclasses.replace(
        m,
        centre=dataclasses.replace(m.centre, brightness=m.centre.brightness * wear),
        edges=dataclasses.replace(m.edges, brightness=m.edges.brightness * wear),
    )
    return dataclasses.replace(
        route,
        surface=_vary(route.surface, rng, k),
        background=_vary(route.background, rng, k),
        left=tuple(dataclasses.replace(b, texture=_vary(b.texture, rng, k)) for b in route.left),
        right=tuple(dataclasses.replace(b, texture=_vary(b.texture, rng, k)) for b in route.right),
        markings=markings,
    )
