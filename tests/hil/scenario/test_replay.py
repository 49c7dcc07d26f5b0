"""Replay finds the weight set a flight flew from its log."""

from __future__ import annotations

from pathlib import Path

import pytest

from a3d.errors import ConfigError
from a3d.flight_log import FlightLogWriter
from hil.scenario.replay import weights_of_log


def _log(path: Path, **metadata: str) -> Path:
    FlightLogWriter(path, metadata=metadata, monotonic_ns=0).close()
    return path


def test_the_log_names_the_weight_set_replay_loads(tmp_path: Path) -> None:
    assert weights_of_log(_log(tmp_path / "old.mcap")) is None  # logs before the field
    assert weights_of_log(_log(tmp_path / "v3.mcap", weights="shipped")) is None
    here = tmp_path / "dronet"
    here.mkdir()
    assert weights_of_log(_log(tmp_path / "d.mcap", weights=str(here))) == here
    gone = _log(tmp_path / "gone.mcap", weights=str(tmp_path / "elsewhere"))
    with pytest.raises(ConfigError, match=r"elsewhere, which is not here: give --weights"):
        weights_of_log(gone)
