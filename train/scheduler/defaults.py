"""Where the shipped environment data lives, and building a simulator config from options."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from a3d.device_profile import load_edge_profile, load_onboard_profile
from a3d.errors import ConfigError
from a3d.scheduler.latency import (
    DEFAULT_EDGE_PROFILE,
    DEFAULT_ONBOARD_PROFILE,
    DEFAULT_RTT_S,
    LatencyModel,
)
from onboard.core.edge_fallback import FallbackConfig
from train.scheduler.drone_sim import SimConfig
from train.scheduler.prediction_table import PredictionTable

TABLE_NAME = "prediction_table.npz"


def shipped_table_path() -> Path:
    return Path(str(resources.files("train.scheduler") / "data" / TABLE_NAME))


def load_table(path: str | Path | None = None) -> PredictionTable:
    """The shipped prediction table (default) or one at ``path``."""
    p = Path(path) if path is not None else shipped_table_path()
    if path is None and not p.is_file():
        raise ConfigError(
            f"the package ships no prediction table yet ({p}); generate it with "
            "scripts/make_prediction_table.py or pass --table"
        )
    return PredictionTable.load(p)


def sim_config(
    onboard_profile: str = DEFAULT_ONBOARD_PROFILE,
    edge_profile: str = DEFAULT_EDGE_PROFILE,
    rtt_s: float = DEFAULT_RTT_S,
    offload_deadline_s: float | None = None,
) -> SimConfig:
    latency = LatencyModel(
        load_onboard_profile(onboard_profile), load_edge_profile(edge_profile), rtt_s
    )
    return SimConfig(latency, fallback=FallbackConfig(offload_deadline_s=offload_deadline_s))
