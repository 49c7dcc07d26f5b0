"""Replay of a flight's setpoints under the command law its log names.

A virtual-time flight with PNG frames is replayed by ``hil.scenario.replay`` (what
``a3d hil replay`` runs): the supervisor and the law, fed the logged decisions, must give
every logged setpoint exactly, under either law; replayed under the other law they
differ. A log from before the ``command_law`` key flew DroNet's law.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a3d.nav.engines import NavEngine, load_engine
from hil.scenario.replay import replay
from hil.scenario.replay_control import law_from_metadata
from onboard.core.command_law import DRONET, PURSUIT
from sim.flight.spec import FlightSpec
from sim.flight.virtual_flight import run_virtual_flight
from sim.flight.world_view import FLIGHT_ENGINE
from tests.hil.test_flight import ROUTE


@pytest.fixture(scope="module")
def engine() -> NavEngine:
    return load_engine(FLIGHT_ENGINE, 1)


@pytest.fixture(scope="module")
def route_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("route") / "test_straight.json"
    path.write_text(json.dumps(ROUTE))
    return path


@pytest.mark.parametrize(("law", "other"), [(PURSUIT, DRONET), (DRONET, PURSUIT)])
def test_replay_reproduces_the_setpoints_of_either_law(
    law: str, other: str, route_file: Path, tmp_path: Path, engine: NavEngine
) -> None:
    spec = FlightSpec(
        route=str(route_file),
        clock="virtual",
        policy="local",
        command_law=law,
        v_max_m_s=2.0,
        log_frames="png",
        log=tmp_path / f"{law}.mcap",
    )
    summary = run_virtual_flight(spec, engine)
    assert summary.command_law == law and json.loads(summary.to_json())["command_law"] == law
    report = replay(summary.log_path, engine)
    assert report.ok, report.text()
    assert report.command_law == law and report.setpoints > 100
    assert report.setpoint_max_diff == 0.0
    changed = replay(summary.log_path, engine, command_law=other)
    assert not changed.ok and changed.setpoint_max_diff > 1e-3


def test_a_log_without_the_key_flew_dronet() -> None:
    law, altitude = law_from_metadata({"v_max_m_s": "4.5", "yaw_gain_per_s": "0.8"})
    assert (law.law, law.v_max_m_s, law.yaw_gain_per_s, altitude) == (DRONET, 4.5, 0.8, 2.5)
    assert law_from_metadata({"command_law": PURSUIT})[0].law == PURSUIT
    assert law_from_metadata({"command_law": PURSUIT}, DRONET)[0].law == DRONET
