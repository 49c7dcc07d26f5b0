"""The review's north-up map: the route from the log's ``map.json``, a legend and a scale
bar, in map units (metres) so that they stay with the map when it is zoomed."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader
from a3d.log_channels import MAP_ATTACHMENT

# The review's colours (RGB), shared by the map and the plots.
RED, GREEN, BLUE = [230, 70, 70], [70, 190, 90], [80, 140, 255]
GREY, YELLOW, ORANGE = [150, 150, 150], [210, 200, 90], [255, 160, 40]
DARK = [60, 60, 60]


def ne_to_xy(points_ne: Iterable[Iterable[float]]) -> np.ndarray:
    """Map view coordinates: x = east, y = -north, so that north is up on screen."""
    a = np.asarray(list(points_ne), dtype=np.float64).reshape(-1, 2)
    return np.stack([a[:, 1], -a[:, 0]], axis=1)


def load_map(reader: FlightLogReader) -> dict[str, Any] | None:
    raw = reader.attachments.get(MAP_ATTACHMENT)
    if raw is None:
        return None
    try:
        m = json.loads(raw)
        for item in [*m.get("lines", []), *m.get("polygons", [])]:
            ne_to_xy(item["points_ne_m"])
            str(item["name"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"{reader.path}: attachment {MAP_ATTACHMENT} is malformed: {exc}"
        ) from None
    return dict(m)


def log_map(rec: Any, rr: Any, m: dict[str, Any]) -> list[np.ndarray]:
    """The road lines and obstacle outlines, one entity each (few entities load fast)."""
    lines = [ne_to_xy(item["points_ne_m"]) for item in m.get("lines", [])]
    polys = [ne_to_xy(item["points_ne_m"]) for item in m.get("polygons", [])]
    polys = [np.vstack([p, p[:1]]) for p in polys]
    if lines:
        colors = [item.get("color", GREY) for item in m.get("lines", [])]
        rec.log("/map/road", rr.LineStrips2D(lines, colors=colors, radii=[-1.0]), static=True)
    if polys:
        colors = [item.get("color", RED) for item in m.get("polygons", [])]
        rec.log("/map/obstacles", rr.LineStrips2D(polys, colors=colors, radii=[-1.0]), static=True)
    return lines + polys


def nice_length(span_m: float) -> float:
    """A round scale-bar length near a fifth of ``span_m`` (1, 2 or 5 times a power of 10)."""
    target = max(span_m / 5, 1e-3)
    p = 10 ** math.floor(math.log10(target))
    return min((k * p for k in (1, 2, 5, 10)), key=lambda x: abs(x - target))


def legend_and_scale(
    rec: Any, rr: Any, lo: np.ndarray, hi: np.ndarray, items: list[tuple[str, list[int]]]
) -> None:
    """A legend in the map's top-left corner and a scale bar at its bottom left, in map
    units (metres), so they stay with the map when it is zoomed."""
    w, h = hi - lo
    row, seg = 0.045 * h, 0.06 * w
    x = lo[0] + 0.02 * w
    ys = [lo[1] + row * (i + 1) for i in range(len(items))]
    colors = [c for _, c in items]
    rec.log(
        "/map/legend",
        rr.LineStrips2D([[[x, y], [x + seg, y]] for y in ys], colors=colors, radii=[-2.0]),
        static=True,
    )
    rec.log(
        "/map/legend/labels",
        rr.Points2D(
            [[x + seg + 0.01 * w, y] for y in ys],
            radii=[-0.5],
            colors=colors,
            labels=[label for label, _ in items],
            show_labels=True,
        ),
        static=True,
    )
    length = nice_length(float(w))
    x0, y0 = lo[0] + 0.02 * w, hi[1] - row
    tick = 0.015 * h
    rec.log(
        "/map/scale",
        rr.LineStrips2D(
            [[[x0, y0 - tick], [x0, y0], [x0 + length, y0], [x0 + length, y0 - tick]]],
            colors=[DARK],
            radii=[-1.5],
        ),
        static=True,
    )
    rec.log(
        "/map/scale/label",
        rr.Points2D(
            [[x0 + length, y0]],
            radii=[-0.5],
            colors=[DARK],
            labels=[f"{length:g} m"],
            show_labels=True,
        ),
        static=True,
    )
