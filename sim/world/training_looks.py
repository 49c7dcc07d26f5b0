"""The looks of generated training routes (:mod:`sim.world.generator`): a family of
plausible road styles (asphalt with lines, concrete with joints, unpaved tracks) and
roadsides, as route-file JSON. Narrower than the schema on purpose: the routes that look
unlike them are :func:`sim.world.looks.random_look`'s. Each function draws from ``rng`` in
a fixed order, so a seed always gives the same route."""

from __future__ import annotations

from typing import Any

import numpy as np


def _flat_texture(rng: np.random.Generator, kind: str, **extra: float) -> dict[str, Any]:
    base = {
        "asphalt": 0.32,
        "concrete": 0.6,
        "grass": 0.42,
        "gravel": 0.5,
        "sand": 0.7,
        "soil": 0.38,
        "water": 0.22,
    }[kind]
    return {
        "kind": kind,
        "brightness": round(float(np.clip(base * rng.uniform(0.75, 1.25), 0.08, 0.92)), 3),
        **{k: round(v, 3) for k, v in extra.items()},
    }


def road_style(rng: np.random.Generator) -> dict[str, Any]:
    """A road: width, surface texture and line markings."""
    style = rng.choice(["two_lane", "lane", "pavement", "track"], p=[0.4, 0.25, 0.25, 0.1])
    if style == "two_lane":
        width = rng.uniform(5.5, 8.0)
        surface = _flat_texture(rng, "asphalt")
        centre = {
            "style": str(rng.choice(["dashed", "solid"], p=[0.8, 0.2])),
            "width_m": rng.uniform(0.1, 0.15),
            "dash_m": rng.uniform(2.0, 4.0),
            "gap_m": rng.uniform(3.0, 8.0),
        }
        edges = {
            "style": "solid",
            "width_m": rng.uniform(0.1, 0.15),
            "inset_m": rng.uniform(0.15, 0.4),
        }
    elif style == "lane":
        width = rng.uniform(3.5, 5.5)
        surface = _flat_texture(rng, "asphalt")
        centre = {"style": "none"}
        edges = {
            "style": str(rng.choice(["solid", "dashed"])),
            "width_m": rng.uniform(0.1, 0.15),
            "inset_m": rng.uniform(0.1, 0.3),
            "dash_m": 1.0,
            "gap_m": 1.0,
        }
    elif style == "pavement":
        width = rng.uniform(3.5, 6.0)
        surface = _flat_texture(rng, "concrete", joint_spacing_m=rng.uniform(1.0, 3.0))
        centre = {
            "style": str(rng.choice(["dashed", "none"])),
            "width_m": rng.uniform(0.08, 0.12),
            "dash_m": rng.uniform(1.0, 2.0),
            "gap_m": rng.uniform(2.0, 4.0),
        }
        edges = {"style": "solid", "width_m": rng.uniform(0.1, 0.15), "inset_m": 0.075}
    else:
        width = rng.uniform(3.0, 4.5)
        surface = _flat_texture(rng, str(rng.choice(["gravel", "soil", "sand"])))
        centre = {"style": "none"}
        edges = {"style": "none"}
    for m in (centre, edges):
        m["brightness"] = round(float(rng.uniform(0.7, 0.95)), 3)
        for k, v in list(m.items()):
            if isinstance(v, float):
                m[k] = round(v, 3)
    return {
        "width_m": round(float(width), 2),
        "surface": surface,
        "markings": {"centre": centre, "edges": edges},
    }


def roadside_style(rng: np.random.Generator, road_kind: str) -> dict[str, Any]:
    """Both roadsides' bands (a gravel shoulder beside most asphalt) and the background."""
    side_kinds = ["grass", "gravel", "soil", "sand", "concrete", "water"]
    out: dict[str, Any] = {}
    for side in ("left", "right"):
        bands = []
        if road_kind == "asphalt" and rng.random() < 0.7:
            bands.append(
                {
                    "width_m": round(float(rng.uniform(0.5, 1.5)), 2),
                    "texture": _flat_texture(rng, "gravel"),
                }
            )
        for _ in range(int(rng.integers(1, 3))):
            kind = str(rng.choice(side_kinds, p=[0.4, 0.1, 0.15, 0.1, 0.15, 0.1]))
            bands.append(
                {
                    "width_m": round(float(rng.uniform(1.5, 8.0)), 2),
                    "texture": _flat_texture(rng, kind),
                }
            )
        out[side] = bands
    out["background"] = _flat_texture(rng, str(rng.choice(["grass", "soil", "sand", "gravel"])))
    return out
