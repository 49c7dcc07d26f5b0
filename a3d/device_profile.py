"""Device profiles: how long the navigation model takes on a given computer.

A desk machine is far faster than an UP Core or a Jetson Nano, so HIL pads each measured
compute time up to the profile's, and the numerical environment draws latencies from
profiles. Two kinds:

* ``onboard``: latency per input resolution on the drone's computer;
* ``edge``: latency per resolution and allocated CPU cores on the edge server.

A resolution between two measured ones (the original DroNet's 200 px) takes the latency
interpolated linearly in the pixel count between them (the model's multiply-adds grow
with it); outside the measured range there is no latency and a ConfigError says so.

Profiles are JSON files (schema below); the shipped ones live in ``a3d/profiles/``.
``a3d edge profile`` / ``a3d profile`` measure a real machine and write the same format::

    {"name": "jetson_nano", "kind": "onboard", "source": "where the numbers come from",
     "latency_s": {"448": 0.70, "224": 0.25, "112": 0.11}}
    {"name": "paper_workstation", "kind": "edge", "source": "...",
     "cores": [0.5, 1, 2, 4, 8], "latency_s": {"448": [...], "224": [...], "112": [...]}}
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from a3d.json_files import read_json_file, read_shipped_json

RESOLUTIONS_PX: tuple[int, ...] = (448, 224, 112)


def between(measured: list[int], resolution_px: int, where: str) -> tuple[int, int, float]:
    """The measured resolutions around ``resolution_px`` and its weight on the upper one,
    linear in the pixel count; a ConfigError outside the measured range."""
    ordered = sorted(measured)
    if resolution_px in ordered:
        return resolution_px, resolution_px, 0.0
    above = [r for r in ordered if r > resolution_px]
    below = [r for r in ordered if r < resolution_px]
    if not above or not below:
        raise ConfigError(
            f"{where} has no latency for {resolution_px} px (it has {ordered}; a resolution "
            "between two of them is interpolated)"
        )
    lo, hi = below[-1], above[0]
    return lo, hi, (resolution_px**2 - lo**2) / (hi**2 - lo**2)


@dataclass(frozen=True)
class OnboardProfile:
    name: str
    latency_s: dict[int, float]
    source: str = ""

    def latency(self, resolution_px: int) -> float:
        if resolution_px in self.latency_s:
            return self.latency_s[resolution_px]
        where = f"onboard profile {self.name!r}"
        lo, hi, w = between(list(self.latency_s), resolution_px, where)
        return (1 - w) * self.latency_s[lo] + w * self.latency_s[hi]


@dataclass(frozen=True)
class EdgeProfile:
    name: str
    cores: tuple[float, ...]
    latency_s: dict[int, tuple[float, ...]]
    source: str = ""
    _log_cores: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_log_cores", np.log(np.asarray(self.cores, dtype=float)))

    def latency(self, resolution_px: int, cores: float) -> float:
        """Latency at ``cores`` (interpolated in log-log; clamped to the measured range).

        Zero cores means no service: infinite latency.
        """
        if not cores > 0:
            return math.inf
        lo, hi, w = between(list(self.latency_s), resolution_px, f"edge profile {self.name!r}")
        x = math.log(min(max(cores, self.cores[0]), self.cores[-1]))

        def at(r: int) -> float:
            lat = np.log(np.asarray(self.latency_s[r]))
            return float(np.exp(np.interp(x, self._log_cores, lat)))

        return at(lo) if w == 0.0 else (1 - w) * at(lo) + w * at(hi)


Profile = OnboardProfile | EdgeProfile


def _positive(where: str, v: Any) -> float:
    if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"{where}: expected a positive number of seconds, got {v!r}")
    return float(v)


def parse_profile(data: Any, origin: str = "<profile>") -> Profile:
    """Validate a profile's JSON object; errors name the file and the bad entry."""
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: a profile is a JSON object")
    name, kind = data.get("name"), data.get("kind")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{origin}: missing 'name'")
    lat = data.get("latency_s")
    if not isinstance(lat, dict) or not lat:
        raise ConfigError(f"{origin}: missing 'latency_s' (resolution -> seconds)")
    try:
        res_keys = {int(k): v for k, v in lat.items()}
    except ValueError:
        raise ConfigError(f"{origin}: latency_s keys must be resolutions in px") from None
    source = str(data.get("source", ""))
    if kind == "onboard":
        return OnboardProfile(
            name,
            {r: _positive(f"{origin}: latency_s[{r}]", v) for r, v in res_keys.items()},
            source,
        )
    if kind == "edge":
        cores = data.get("cores")
        if not isinstance(cores, list) or len(cores) < 1:
            raise ConfigError(f"{origin}: an edge profile needs 'cores': [c0, c1, ...]")
        c = tuple(_positive(f"{origin}: cores[{i}]", v) for i, v in enumerate(cores))
        if any(b <= a for a, b in itertools.pairwise(c)):
            raise ConfigError(f"{origin}: 'cores' must increase strictly")
        table: dict[int, tuple[float, ...]] = {}
        for r, row in res_keys.items():
            if not isinstance(row, list) or len(row) != len(c):
                raise ConfigError(f"{origin}: latency_s[{r}] needs one value per core count")
            table[r] = tuple(
                _positive(f"{origin}: latency_s[{r}][{i}]", v) for i, v in enumerate(row)
            )
        return EdgeProfile(name, c, table, source)
    raise ConfigError(f"{origin}: 'kind' must be 'onboard' or 'edge', got {kind!r}")


def profile_to_json(p: Profile) -> dict[str, Any]:
    if isinstance(p, OnboardProfile):
        return {
            "name": p.name,
            "kind": "onboard",
            "source": p.source,
            "latency_s": {str(r): v for r, v in sorted(p.latency_s.items(), reverse=True)},
        }
    return {
        "name": p.name,
        "kind": "edge",
        "source": p.source,
        "cores": list(p.cores),
        "latency_s": {str(r): list(v) for r, v in sorted(p.latency_s.items(), reverse=True)},
    }


def shipped_profiles() -> list[str]:
    root = resources.files("a3d") / "profiles"
    return sorted(p.name.removesuffix(".json") for p in root.iterdir() if p.name.endswith(".json"))


def load_profile(name_or_path: str | Path) -> Profile:
    """A shipped profile by name (``jetson_nano``) or a profile file by path."""
    path = Path(name_or_path)
    if path.suffix == ".json" or path.exists():
        data, origin = read_json_file(path, "device profile")
    else:
        missing = f"no device profile {name_or_path!r}; shipped: {', '.join(shipped_profiles())}"
        data, origin = read_shipped_json("a3d", f"profiles/{name_or_path}.json", missing)
    return parse_profile(data, origin)


CONST_PREFIX = "const:"


def const_onboard_profile(latency_s: float) -> OnboardProfile:
    """The same latency at every resolution: a forced end-to-end latency (the paper's
    Fig. 3 and 13a experiments), spelled ``const:SECONDS`` wherever a profile is named."""
    if not (math.isfinite(latency_s) and latency_s > 0):
        raise ConfigError(f"a forced latency must be a finite time > 0 s, got {latency_s}")
    return OnboardProfile(
        f"{CONST_PREFIX}{latency_s:g}",
        dict.fromkeys(RESOLUTIONS_PX, float(latency_s)),
        "forced: the same latency at every resolution",
    )


def load_onboard_profile(name_or_path: str | Path) -> OnboardProfile:
    text = str(name_or_path)
    if text.startswith(CONST_PREFIX):
        try:
            value = float(text.removeprefix(CONST_PREFIX))
        except ValueError:
            raise ConfigError(f"{text!r}: expected const:SECONDS, e.g. const:0.588") from None
        return const_onboard_profile(value)
    p = load_profile(name_or_path)
    if not isinstance(p, OnboardProfile):
        raise ConfigError(f"{name_or_path}: is an edge profile, an onboard one is needed")
    return p


def load_edge_profile(name_or_path: str | Path) -> EdgeProfile:
    p = load_profile(name_or_path)
    if not isinstance(p, EdgeProfile):
        raise ConfigError(f"{name_or_path}: is an onboard profile, an edge one is needed")
    return p
