"""``a3d hil run``: fly a route on a desk; ``a3d hil replay``: re-run a flight's decisions."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from a3d.engine_kinds import ENGINE_KINDS
from a3d.errors import ConfigError
from a3d.extras import missing
from a3d.options.settings import add_config_options, add_options, build
from a3d.options.types import NON_NEGATIVE, input_dir, input_file
from onboard.config import SPEED_M_S, YAW_GAIN_PER_S
from onboard.core.command_law import COMMAND_LAWS


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    from sim.flight.spec import FlightSpec

    p = sub.add_parser(
        "run",
        help="fly a whole route on a desk: edge, link, autopilot, camera, onboard app",
        description="Fly a route with every real part in its own process: the edge server "
        "(CURVE, cgroup containers, allocator), a trace-shaped link, the mock PX4, the "
        "simulated camera and the onboard app flying through MAVSDK. Ends at the route's "
        "end, on a deviation or on the time limit; prints the summary; writes one MCAP log "
        "per drone with the post-flight ground truth and QoN in it.",
    )
    add_options(p, FlightSpec)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_config_options(p, spec=True)
    p.set_defaults(func=_cmd_run)

    r = sub.add_parser(
        "replay",
        help="re-run a flight's decision core on its recorded inputs and compare (regression)",
        description="Process replay: the onboard app's own objects driven from a logged "
        "flight's inputs. Every decision is made again on its recorded frame with the action "
        "and location that produced it; the scheduler runtime, fed the recorded decisions, "
        "allocations, transfers and probes, must reach every recorded state and action; the "
        "flight controller's supervisor and command law, fed the recorded decisions, must "
        "produce every recorded setpoint. Exits 1 when anything differs beyond the "
        "tolerance.",
    )
    r.add_argument(
        "log", type=input_file("flight log"), help="a flight log (.mcap) with recorded frames"
    )
    r.add_argument(
        "--steering-tol",
        type=NON_NEGATIVE,
        default=None,
        help="steering tolerance [rad] (default: 1e-4 with PNG frames, 0.05 with JPEG frames)",
    )
    r.add_argument(
        "--collision-tol",
        type=NON_NEGATIVE,
        default=None,
        help="collision-probability tolerance (default: 1e-4 with PNG frames, 0.05 with JPEG)",
    )
    r.add_argument("--engine", choices=ENGINE_KINDS, default="fastest", help="inference engine")
    r.add_argument(
        "--weights",
        type=input_dir("weight set"),
        default=None,
        help="the weight set to re-run the decisions with (default: the one the log says "
        "the flight flew)",
    )
    r.add_argument(
        "--v-max",
        type=SPEED_M_S,
        default=None,
        help="replay the command law with this v_max [m/s] instead of the flight's",
    )
    r.add_argument(
        "--yaw-gain",
        type=YAW_GAIN_PER_S,
        default=None,
        help="replay the command law with this yaw gain [1/s] instead of the flight's",
    )
    r.add_argument(
        "--command-law",
        choices=COMMAND_LAWS,
        default=None,
        help="replay the setpoints with this command law instead of the one the log names "
        "(a log without one flew dronet)",
    )
    r.add_argument("--json", action="store_true", help="print the report as JSON")
    r.set_defaults(func=_cmd_replay)


def _cmd_run(ns: argparse.Namespace) -> int:
    import dataclasses
    import sys

    from a3d.signals import sigterm_as_interrupt
    from hil.scenario.runner import run_flight
    from sim.flight.spec import FlightSpec

    spec = build(FlightSpec, ns)
    if spec.clock == "real" and (why := missing("pymavlink")):
        # the mock autopilot would die at start with only its own log saying why
        raise ConfigError(f"a real-time HIL flight needs the mock PX4: {why}")
    if spec.log is None:  # one name for the whole run (it carries the start time)
        spec = dataclasses.replace(spec, log=spec.log_path())
    spec.check_logs(spec.log_path(), inputs=[ns.config, getattr(ns, "from_spec", None)])
    from a3d.nav.artifacts import load_weight_set

    note = load_weight_set(spec.weights).resolution_note()

    def announce(log: Path) -> None:  # once every input is checked
        print(f"a3d hil run: flight log {log}", file=sys.stderr, flush=True)
        if note:  # a single-resolution set: what the scheduler's actions run at
            print(f"a3d hil run: {note}", file=sys.stderr, flush=True)

    with sigterm_as_interrupt():  # SIGTERM lands and ends the flight as Ctrl-C does
        summary = run_flight(spec, announce)
    print(summary.to_json() if ns.json else summary.text(), flush=True)
    return summary.exit_code


def _cmd_replay(ns: argparse.Namespace) -> int:
    import dataclasses
    import json

    from a3d.flight_log import FlightLogReader
    from a3d.nav.engines import load_engine
    from hil.scenario.replay import replay, weights_of_log

    reader = FlightLogReader(ns.log)  # one read: a damaged log is reported once
    weights = ns.weights if ns.weights is not None else weights_of_log(reader)
    with load_engine(ns.engine, threads=1, weights_dir=weights) as engine:
        law: dict[str, float] = {}
        if ns.v_max is not None:
            law["v_max_m_s"] = ns.v_max
        if ns.yaw_gain is not None:
            law["yaw_gain_per_s"] = ns.yaw_gain
        report = replay(reader, engine, ns.steering_tol, ns.collision_tol, ns.command_law, **law)
    if ns.json:
        print(json.dumps({**dataclasses.asdict(report), "ok": report.ok}, indent=2))
    else:
        print(report.text())
    return 0 if report.ok else 1
