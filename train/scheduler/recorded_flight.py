"""Recorded flights: what a drone's camera sees flying a route's centreline at a speed
and frame rate, with a small smooth lateral wander (the offline prediction tables of the
scheduler's numerical environment are made from these)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from a3d.errors import ConfigError
from sim.world.appearance import Appearance
from sim.world.camera import DEFAULT_ALTITUDE_M, CameraConfig, DronePose
from sim.world.labels import LabelConfig, Labels, labels_for
from sim.world.renderer import Renderer
from sim.world.route import Route
from sim.world.route_io import load_route

# The bank angle's g: 9.81, not sim.dynamics' 9.80665, so the shipped prediction table's
# recorded flights stay reproducible byte for byte.
_G_M_S2 = 9.81


@dataclass(frozen=True)
class FlightFrame:
    t_s: float  # time since the flight's first frame
    image: NDArray[np.uint8]
    labels: Labels
    pose: DronePose


def fly_route(
    route: Route | str,
    speed_m_s: float = 5.0,
    rate_hz: float = 30.0,
    wander_m: float = 0.3,
    seed: int = 0,
    start_s_m: float = 0.0,
    distance_m: float | None = None,
    appearance: Appearance | None = None,
    camera: CameraConfig | None = None,
    labels: LabelConfig | None = None,
    altitude_m: float = DEFAULT_ALTITUDE_M,
) -> Iterator[FlightFrame]:
    """Frames a drone's camera would record flying ``route``'s centreline at
    ``speed_m_s``, one every 1 / ``rate_hz`` s, with a smooth lateral wander of about
    ``wander_m`` (a sum of slow sinusoids; heading follows the wandering path, roll the
    turn rate) until ``distance_m`` is flown or the route ends."""
    r = load_route(route) if isinstance(route, str) else route
    if not speed_m_s > 0 or not rate_hz > 0:
        raise ConfigError(f"fly_route: speed and rate must be > 0, got {speed_m_s}, {rate_hz}")
    rng = np.random.default_rng([seed, 6])
    # Wander: three sinusoids with wavelengths 15-80 m, amplitudes summing to wander_m.
    wl = rng.uniform(15.0, 80.0, 3)
    ph = rng.uniform(0.0, 2.0 * math.pi, 3)
    amp = rng.dirichlet(np.ones(3)) * wander_m
    end = r.length_m if distance_m is None else min(r.length_m, start_s_m + distance_m)
    renderer = Renderer(r, camera, texture_seed=seed, noise_seed=seed)
    ap = appearance or Appearance()
    dt = 1.0 / rate_hz
    i = 0
    while True:
        s = start_s_m + i * speed_m_s * dt
        if s > end:
            return
        k = 2.0 * math.pi / wl
        lat = float(np.sum(amp * np.sin(k * s + ph)))
        dlat = float(np.sum(amp * k * np.cos(k * s + ph)))
        d2lat = float(np.sum(-amp * k * k * np.sin(k * s + ph)))
        p = r.pose_at(s)
        rn, re = p.right
        curvature = r.centreline.curvature_at(s) + d2lat
        pose = DronePose(
            p.north_m + lat * rn,
            p.east_m + lat * re,
            -altitude_m,
            p.heading_rad + math.atan(dlat),
            -0.04 * speed_m_s / 5.0,  # nose down to fly forward
            math.atan(speed_m_s**2 * curvature / _G_M_S2),  # banked into the turn
        )
        img = renderer.render(pose, ap, frame_seed=seed * 100_003 + i)
        yield FlightFrame(i * dt, img, labels_for(r, pose, s_hint_m=s, config=labels), pose)
        renderer.prefetch(pose, 1)
        i += 1
