"""``a3d hil run``: fly a route on a desk; ``a3d hil replay``: re-run a flight's decisions."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def _kill(text: str) -> tuple[str, float]:
    part, sep, after = text.partition("@")
    try:
        if not (sep and part):
            raise ValueError
        return part, float(after)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected PART@SECONDS, got {text!r}") from None


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    from a3d.scheduler.policies import POLICY_NAMES
    from hil.link.trace_spec import DEFAULT_TRACE

    p = sub.add_parser(
        "run",
        help="fly a whole route on a desk: edge, link, autopilot, camera, onboard app",
        description="Fly a route with every real part in its own process: the edge server "
        "(CURVE, cgroup containers, allocator), a trace-shaped link, the mock PX4, the "
        "simulated camera and the onboard app flying through MAVSDK. Ends at the route's "
        "end, on a deviation or on the time limit; prints the summary; writes one MCAP log "
        "per drone with the post-flight ground truth and QoN in it.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--route", default="campus", help="shipped route name or route file")
    p.add_argument("--policy", choices=POLICY_NAMES, default="a3d")
    p.add_argument("--action", default=None, help="the action of --policy fixed")
    p.add_argument(
        "--trace",
        action="append",
        default=None,
        help=f"bandwidth trace (file, synthetic:NAME|SEED[xSCALE], const:MBIT); "
        f"repeat for several drones (default {DEFAULT_TRACE}; more drones get "
        "the held-out levels B1..B4)",
    )
    p.add_argument("--v-max", type=float, default=3.0, help="v_max [m/s]")
    p.add_argument(
        "--yaw-gain", type=float, default=1.0, help="yaw rate per radian of steering [1/s]"
    )
    p.add_argument("--altitude", type=float, default=2.5, help="flight altitude [m]")
    p.add_argument(
        "--device-profile",
        default="up_core",
        help="onboard device profile the drone's computer is padded to",
    )
    p.add_argument(
        "--edge-profile",
        default="paper_workstation",
        help="edge device profile the edge's inference is padded to",
    )
    p.add_argument(
        "--edge-cores",
        type=float,
        default=4.0,
        help="lambda: the cores the edge's allocator divides among the drones",
    )
    p.add_argument("--allocator", choices=("a3d", "even", "agnostic", "nobounds"), default="a3d")
    p.add_argument("--drones", type=int, default=1, help="drones flying at once (1-15)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--appearance", choices=("default", "plain", "random"), default="default")
    p.add_argument("--delay-ms", type=float, default=10.0, help="one-way link delay")
    p.add_argument(
        "--clock",
        choices=("real", "virtual"),
        default="real",
        help="virtual: one process, latencies from the profiles and the trace, "
        "far faster than real time",
    )
    p.add_argument(
        "--netem",
        action="store_true",
        help="shape the link in the kernel (network namespaces + tc; root only)",
    )
    p.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="seconds after take-off (default: 3x the route at v_max + 60)",
    )
    p.add_argument(
        "--kill",
        action="append",
        type=_kill,
        default=[],
        metavar="PART@S",
        help="fault injection: SIGKILL a part S seconds after take-off: edge, camera, "
        "link, autopilot (the first drone's) or dN-camera ...; repeatable",
    )
    p.add_argument("--insecure", action="store_true", help="plain TCP to the edge (no CURVE)")
    p.add_argument(
        "--forced-latency-s",
        type=float,
        default=None,
        help="every decision at 448 px on board, applied this long after its capture "
        "(sets --policy fixed --action 448/onboard --device-profile const:L)",
    )
    p.add_argument(
        "--weights",
        default=None,
        help="the navigation model's weight set (a folder with manifest.json; "
        "default: the shipped model)",
    )
    p.add_argument(
        "--log",
        type=Path,
        default=None,
        help="flight log (default: logs/<date>-<time>-<route>-<policy>.mcap)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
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
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    r.add_argument("log", type=Path, help="a flight log (.mcap) with recorded frames")
    r.add_argument(
        "--steering-tol",
        type=float,
        default=None,
        help="rad (default 1e-4 with PNG frames, 0.05 with JPEG frames)",
    )
    r.add_argument(
        "--collision-tol",
        type=float,
        default=None,
        help="(default 1e-4 with PNG frames, 0.05 with JPEG frames)",
    )
    r.add_argument("--engine", choices=("fastest", "onnx", "torchscript"), default="fastest")
    r.add_argument(
        "--v-max",
        type=float,
        default=None,
        help="replay the command law with this v_max [m/s] instead of the flight's",
    )
    r.add_argument(
        "--yaw-gain",
        type=float,
        default=None,
        help="replay the command law with this yaw gain [1/s] instead of the flight's",
    )
    r.add_argument("--json", action="store_true", help="print the report as JSON")
    r.set_defaults(func=_cmd_replay)


def _cmd_run(ns: argparse.Namespace) -> int:
    import dataclasses
    import sys

    from hil.link.trace_spec import DEFAULT_TRACE
    from hil.scenario.runner import run_flight
    from hil.scenario.spec import FlightSpec

    spec = FlightSpec(
        route=ns.route,
        policy=ns.policy,
        action=ns.action,
        traces=tuple(ns.trace or [DEFAULT_TRACE]),
        v_max_m_s=ns.v_max,
        yaw_gain_per_s=ns.yaw_gain,
        altitude_m=ns.altitude,
        device_profile=ns.device_profile,
        edge_profile=ns.edge_profile,
        edge_cores=ns.edge_cores,
        allocator=ns.allocator,
        seed=ns.seed,
        log=ns.log,
        drones=ns.drones,
        clock=ns.clock,
        netem=ns.netem,
        time_limit_s=ns.time_limit,
        delay_ms=ns.delay_ms,
        appearance=ns.appearance,
        kills=tuple(ns.kill),
        insecure=ns.insecure,
        forced_latency_s=ns.forced_latency_s,
        weights=ns.weights,
    )
    if spec.log is None:  # one name for the whole run (it carries the start time)
        spec = dataclasses.replace(spec, log=spec.log_path())
    print(f"a3d hil run: flight log {spec.log}", file=sys.stderr, flush=True)
    summary = run_flight(spec)
    print(summary.to_json() if ns.json else summary.text(), flush=True)
    return summary.exit_code


def _cmd_replay(ns: argparse.Namespace) -> int:
    import dataclasses
    import json

    from a3d.nav.engines import load_engine
    from hil.scenario.replay import replay

    with load_engine(ns.engine, threads=1) as engine:
        law: dict[str, float] = {}
        if ns.v_max is not None:
            law["v_max_m_s"] = ns.v_max
        if ns.yaw_gain is not None:
            law["yaw_gain_per_s"] = ns.yaw_gain
        report = replay(ns.log, engine, ns.steering_tol, ns.collision_tol, **law)
    if ns.json:
        print(json.dumps({**dataclasses.asdict(report), "ok": report.ok}, indent=2))
    else:
        print(report.text())
    return 0 if report.ok else 1
