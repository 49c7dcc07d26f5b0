"""Typical JPEG sizes of a camera frame per resolution and quality.

A scheduler that predicts offload latency (``dynamic``) needs the bytes it will send
before it has encoded the frame. The shipped table holds the median sizes measured on
the frames of the prediction table (written by ``scripts/make_prediction_table.py``,
with the renders it measured named in ``source``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.json_files import load_json
from a3d.scheduler.actions import JPEG_QUALITIES, RESOLUTIONS_PX

SHIPPED = "jpeg_sizes.json"

JpegSizes = Mapping[tuple[int, int], float]


def parse_jpeg_sizes(data: Any, origin: str) -> dict[tuple[int, int], float]:
    if not isinstance(data, dict) or not isinstance(data.get("median_bytes"), dict):
        raise ConfigError(f"{origin}: expected {{'median_bytes': {{'448': {{'95': n, ...}}}}}}")
    table = data["median_bytes"]
    out: dict[tuple[int, int], float] = {}
    for r in RESOLUTIONS_PX:
        for q in JPEG_QUALITIES:
            try:
                v = float(table[str(r)][str(q)])
            except (KeyError, TypeError, ValueError):
                raise ConfigError(f"{origin}: no median size for {r} px at JPEG {q}") from None
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"{origin}: size for {r} px at JPEG {q} must be > 0, got {v}")
            out[(r, q)] = v
    return out


def load_jpeg_sizes(path: str | Path | None = None) -> dict[tuple[int, int], float]:
    """The shipped measurements (default) or a file in the same format."""
    data, origin = load_json(
        path,
        "a3d.scheduler",
        f"data/{SHIPPED}",
        "JPEG size table",
        missing="no shipped JPEG size table (a3d/scheduler/data/jpeg_sizes.json): run "
        "scripts/make_prediction_table.py, or pass the sizes explicitly",
    )
    return parse_jpeg_sizes(data, origin)


def jpeg_sizes_to_json(sizes: JpegSizes, source: str) -> dict[str, Any]:
    return {
        "source": source,
        "median_bytes": {
            str(r): {str(q): round(float(sizes[(r, q)]), 1) for q in JPEG_QUALITIES}
            for r in RESOLUTIONS_PX
        },
    }
