"""The options of ``a3d hil replay`` as the fields of :class:`ReplaySettings`, and the
replay they run (:func:`hil.scenario.replay.replay`). Light on imports: the ``a3d``
parser is built from this class."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from a3d.engine_kinds import DEFAULT_ENGINE_KIND, ENGINE_KINDS
from a3d.options.settings import option
from a3d.options.types import NON_NEGATIVE, input_dir, input_file
from onboard.config import SPEED_M_S, YAW_GAIN_PER_S
from onboard.core.command_law import COMMAND_LAWS


@dataclass(frozen=True, kw_only=True)
class ReplaySettings:
    log: Path = field(
        metadata=option(
            "a flight log (.mcap) with recorded frames",
            positional=True,
            type=input_file("flight log"),
        )
    )
    steering_tol: float | None = field(
        default=None,
        metadata=option(
            "steering tolerance [rad] (default: 1e-4 with PNG frames, 0.05 with JPEG frames)",
            type=NON_NEGATIVE,
        ),
    )
    collision_tol: float | None = field(
        default=None,
        metadata=option(
            "collision-probability tolerance (default: 1e-4 with PNG frames, 0.05 with JPEG)",
            type=NON_NEGATIVE,
        ),
    )
    engine: str = field(
        default=DEFAULT_ENGINE_KIND, metadata=option("inference engine", choices=ENGINE_KINDS)
    )
    # None: the weight set the log says the flight flew
    weights: Path | None = field(
        default=None,
        metadata=option(
            "the weight set to re-run the decisions with (default: the one the log says "
            "the flight flew)",
            type=input_dir("weight set"),
        ),
    )
    v_max: float | None = field(
        default=None,
        metadata=option(
            "replay the command law with this v_max [m/s] instead of the flight's",
            type=SPEED_M_S,
        ),
    )
    yaw_gain: float | None = field(
        default=None,
        metadata=option(
            "replay the command law with this yaw gain [1/s] instead of the flight's",
            type=YAW_GAIN_PER_S,
        ),
    )
    command_law: str | None = field(
        default=None,
        metadata=option(
            "replay the setpoints with this command law instead of the one the log names "
            "(a log without one flew dronet)",
            choices=COMMAND_LAWS,
        ),
    )
    json: bool = field(default=False, metadata=option("print the report as JSON", negatable=False))


def run_replay(s: ReplaySettings) -> int:
    """``a3d hil replay``: print the report; 1 when anything differs beyond the tolerance."""
    import dataclasses
    import json

    from a3d.flight_log import FlightLogReader
    from a3d.nav.engines import load_engine
    from hil.scenario.replay import replay, weights_of_log

    reader = FlightLogReader(s.log)  # one read: a damaged log is reported once
    weights = s.weights if s.weights is not None else weights_of_log(reader)
    with load_engine(s.engine, threads=1, weights_dir=weights) as engine:
        law: dict[str, float] = {}
        if s.v_max is not None:
            law["v_max_m_s"] = s.v_max
        if s.yaw_gain is not None:
            law["yaw_gain_per_s"] = s.yaw_gain
        report = replay(reader, engine, s.steering_tol, s.collision_tol, s.command_law, **law)
    if s.json:
        print(json.dumps({**dataclasses.asdict(report), "ok": report.ok}, indent=2))
    else:
        print(report.text())
    return 0 if report.ok else 1
