"""Random looks over everything a route file may say about appearance (domain randomisation).

:func:`random_look` keeps a route's geometry, bands' widths and obstacles' places and
draws everything else a route file may hold about how it looks, over the schema's whole
ranges (:data:`sim.world.route_io.TEXTURE_RANGES`, the line-marking bounds): the road
surface, every roadside band and the background get any of the texture kinds with any
brightness, variation, grain, patch size and concrete joints; the centre and edge lines
any style, width, brightness, dash and gap; obstacles any brightness, tunnels any light
level, shadows any darkness.

One constraint is added: the road must stand out from what borders it. A road whose
surface has the brightness of its roadside and no edge line is valid in a file, but no
camera pilot can see it; on each side the road differs from its first band (or the
background) by at least :data:`MIN_EDGE_CONTRAST` in brightness, or a painted edge line
does. Tunnels keep some light (0.1-1) and shadows some brightness (darkness 0-0.8):
in the dark there is nothing to see either. Grain and patch sizes are drawn
log-uniformly (their ranges span decades); variation is weighted towards the small
values real surfaces have (``u**2``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sim.world.route import TEXTURE_KINDS, Band, LineMarking, Markings, Route, TextureSpec
from sim.world.route_io import (
    LINE_DASH_MIN_M,
    LINE_GAP_MIN_M,
    LINE_STYLES,
    LINE_WIDTH_RANGE_M,
    TEXTURE_RANGES,
)

MIN_EDGE_CONTRAST = 0.08  # brightness difference, 0..1, between road and roadside
_MAX_DASH_M = 10.0  # dash and gap are open above in the schema; a 10 m dash is a line
_MAX_GAP_M = 15.0
_ATTEMPTS = 50
# No light at all (a tunnel of brightness 0, a black shadow) leaves nothing to see.
_TUNNEL_LIGHT = (0.1, 1.0)
_SHADOW_DARKNESS = (0.0, 0.8)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(math.log(lo), math.log(hi))))


def random_texture(rng: np.random.Generator, kind: str | None = None) -> TextureSpec:
    """Any texture a route file may hold (``kind`` given or drawn from every kind)."""
    r = TEXTURE_RANGES
    joints = rng.random() < 0.35
    return TextureSpec(
        kind=str(kind if kind is not None else rng.choice(TEXTURE_KINDS)),
        brightness=float(rng.uniform(*r["brightness"])),
        variation=float(r["variation"][1] * rng.random() ** 2),
        grain_m=_log_uniform(rng, *r["grain_m"]),
        patch_m=_log_uniform(rng, *r["patch_m"]),
        joint_spacing_m=float(rng.uniform(0.3, r["joint_spacing_m"][1])) if joints else 0.0,
        joint_darkness=float(rng.uniform(*r["joint_darkness"])),
    )


def random_line(rng: np.random.Generator, max_inset_m: float) -> LineMarking:
    """Any line marking (style, width, brightness, dash, gap, inset below ``max_inset_m``)."""
    return LineMarking(
        style=str(rng.choice(LINE_STYLES)),
        width_m=_log_uniform(rng, *LINE_WIDTH_RANGE_M),
        brightness=float(rng.uniform(0.0, 1.0)),
        dash_m=_log_uniform(rng, LINE_DASH_MIN_M, _MAX_DASH_M),
        gap_m=_log_uniform(rng, LINE_GAP_MIN_M, _MAX_GAP_M),
        inset_m=float(rng.uniform(0.0, max(max_inset_m, 0.0))),
    )


def _stands_out(road: TextureSpec, edges: LineMarking, border: TextureSpec) -> bool:
    if abs(road.brightness - border.brightness) >= MIN_EDGE_CONTRAST:
        return True
    painted = edges.style != "none" and edges.width_m >= 0.05
    return painted and abs(edges.brightness - road.brightness) >= 2 * MIN_EDGE_CONTRAST


def random_look(route: Route, rng: np.random.Generator) -> Route:
    """``route`` with a random look (see the module doc); geometry and obstacles' places,
    sizes and kinds are unchanged, so labels and flight ends are the same."""
    hw = route.half_width_m
    surface = random_texture(rng)
    left = tuple(dataclasses.replace(b, texture=random_texture(rng)) for b in route.left)
    right = tuple(dataclasses.replace(b, texture=random_texture(rng)) for b in route.right)
    background = random_texture(rng)
    centre = random_line(rng, hw)
    # The edge line's width plus its inset must stay inside the road.
    edges = random_line(rng, 0.0)
    edges = dataclasses.replace(
        edges,
        width_m=min(edges.width_m, hw),
        inset_m=float(rng.uniform(edges.width_m / 2.0, max(hw * 0.5, edges.width_m / 2.0))),
    )
    borders = [_first(left, background), _first(right, background)]
    for _ in range(_ATTEMPTS):
        if all(_stands_out(surface, edges, b) for b in borders):
            break
        surface = dataclasses.replace(surface, brightness=float(rng.uniform(0.0, 1.0)))
    else:  # nothing found: push the road away from its brighter or darker border
        mean = float(np.mean([b.brightness for b in borders]))
        b = mean + 0.3 if mean < 0.5 else mean - 0.3
        surface = dataclasses.replace(surface, brightness=b)
    return dataclasses.replace(
        route,
        surface=surface,
        left=left,
        right=right,
        background=background,
        markings=Markings(centre=centre, edges=edges),
        obstacles=tuple(
            dataclasses.replace(o, brightness=float(rng.uniform(0.0, 1.0))) for o in route.obstacles
        ),
        tunnels=tuple(
            dataclasses.replace(t, brightness=float(rng.uniform(*_TUNNEL_LIGHT)))
            for t in route.tunnels
        ),
        shadows=tuple(
            dataclasses.replace(s, darkness=float(rng.uniform(*_SHADOW_DARKNESS)))
            for s in route.shadows
        ),
    )


def _first(bands: tuple[Band, ...], background: TextureSpec) -> TextureSpec:
    return bands[0].texture if bands else background
