"""The offloading-ratio regression R(b) of the paper's Sec. VI-A (Fig. 12 right).

The paper observed that a drone's offloading ratio grows logarithmically with its
bandwidth and fitted a logarithmic regression to it; Algorithm 1 uses that regression to
estimate each drone's reliance on the edge from its bandwidth alone. Here::

    R(b) = clip(intercept + slope * ln(b / 1 Mbit/s), 0, 1)

The coefficients are fitted by ``scripts/fit_offload_regression.py`` from a CSV of
(bandwidth, offloading ratio) observations and stored as JSON next to the CSV in
``groundstation/data/``; the JSON records where the data came from. Pure functions only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError
from a3d.json_files import load_json

DEFAULT_REGRESSION_NAME = "offload_regression.json"
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OffloadRegression:
    """R(b): offloading ratio in [0, 1] from bandwidth in Mbit/s (logarithmic)."""

    intercept: float
    slope: float
    source: str = ""
    r_squared: float = math.nan
    samples: int = 0

    def ratio(self, bandwidth_mbit_s: float) -> float:
        return float(self.ratios(np.asarray([bandwidth_mbit_s], dtype=float))[0])

    def ratios(self, bandwidth_mbit_s: npt.ArrayLike) -> FloatArray:
        """Vectorised R. Zero or negative bandwidth means no offloading (ratio 0)."""
        b = np.asarray(bandwidth_mbit_s, dtype=float)
        if np.isnan(b).any():
            raise ValueError("bandwidth is NaN: resolve unknown bandwidths before R(b)")
        with np.errstate(divide="ignore", invalid="ignore"):
            f = self.intercept + self.slope * np.log(np.where(b > 0, b, 1.0))
        f = np.where(b > 0, f, 0.0)
        return np.clip(f, 0.0, 1.0)

    def to_json(self) -> dict[str, Any]:
        return {
            "model": "offload_ratio = clip(intercept + slope * ln(bandwidth_mbit_s), 0, 1)",
            "intercept": self.intercept,
            "slope": self.slope,
            "r_squared": None if math.isnan(self.r_squared) else self.r_squared,  # JSON has no NaN
            "samples": self.samples,
            "source": self.source,
        }


def fit_log_regression(
    bandwidth_mbit_s: Sequence[float] | FloatArray,
    offload_ratio: Sequence[float] | FloatArray,
    source: str = "",
) -> OffloadRegression:
    """Least-squares fit of ``ratio = a + c ln(b)`` (the paper's logarithmic regression)."""
    b = np.asarray(bandwidth_mbit_s, dtype=float)
    f = np.asarray(offload_ratio, dtype=float)
    if b.shape != f.shape or b.ndim != 1:
        raise ConfigError(f"need two equal-length columns, got shapes {b.shape} and {f.shape}")
    if b.size < 2:
        raise ConfigError(f"need at least two observations to fit R(b), got {b.size}")
    if not (np.isfinite(b).all() and (b > 0).all()):
        raise ConfigError("every bandwidth must be a positive number of Mbit/s")
    if not (np.isfinite(f).all() and ((f >= 0) & (f <= 1)).all()):
        raise ConfigError("every offloading ratio must lie in [0, 1]")
    x = np.log(b)
    if np.ptp(x) == 0:
        raise ConfigError("all observations have the same bandwidth: the slope is undefined")
    ss_tot = float(((f - f.mean()) ** 2).sum())
    if ss_tot == 0:
        # One ratio at every bandwidth (a policy that always offloads, say): R is that
        # constant; least squares would give a slope of float noise, maybe below 0.
        return OffloadRegression(float(f[0]), 0.0, source, math.nan, int(b.size))
    design = np.stack([np.ones_like(x), x], axis=1)
    (a, c), *_ = np.linalg.lstsq(design, f, rcond=None)
    if c < 0:
        raise ConfigError(
            f"the offloading ratio falls with bandwidth in these observations (slope {c:.4g} "
            "per ln Mbit/s); Algorithm 1 assumes R grows with it: check the data"
        )
    pred = a + c * x
    ss_res = float(((f - pred) ** 2).sum())
    r2 = 1.0 - ss_res / ss_tot
    return OffloadRegression(float(a), float(c), source, r2, int(b.size))


def parse_regression(data: Any, origin: str) -> OffloadRegression:
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: a regression file is a JSON object")
    try:
        a, c = float(data["intercept"]), float(data["slope"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"{origin}: needs numeric 'intercept' and 'slope'") from None
    if not (math.isfinite(a) and math.isfinite(c)):
        raise ConfigError(f"{origin}: 'intercept' and 'slope' must be finite")
    if c < 0:
        raise ConfigError(
            f"{origin}: slope {c} < 0 would make drones with better links look less "
            "reliant on the edge; Algorithm 1 assumes R grows with bandwidth"
        )
    return OffloadRegression(
        a,
        c,
        str(data.get("source", "")),
        math.nan if data.get("r_squared") is None else float(data["r_squared"]),
        int(data.get("samples", 0)),
    )


def load_regression(path: str | Path | None = None) -> OffloadRegression:
    """The shipped regression (``path=None``) or one from a JSON file."""
    data, origin = load_json(
        path, "groundstation", f"data/{DEFAULT_REGRESSION_NAME}", "regression file"
    )
    return parse_regression(data, origin)
