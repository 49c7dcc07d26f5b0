"""``a3d hil run --clock virtual``: the same flight in one process, in virtual time.

Each drone is a :class:`sim.flight.virtual_drone.VirtualDrone`: the onboard app's own
cores (scheduler runtime, decision ledger, edge fallback, bandwidth estimator, offboard
supervisor, command law) driven event by event, with the camera, the link, the edge and
the airframe simulated (see that module). The edge's allocation round is the server's
own :func:`groundstation.state_sync.plan_round`, every tau, on the bandwidth each drone
last reported in a request header. Events (camera frames, decisions becoming ready,
keeper wake-ups, loop iterations, allocation rounds, pose samples, faults) are processed
in time order; the airframe integrates between them with the last setpoint held. Nothing
sleeps: a 100 s flight takes seconds, and the same spec gives the same flight.
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from pathlib import Path

from a3d.clock import ns_to_s, s_to_ns
from a3d.device_profile import load_edge_profile, load_onboard_profile
from a3d.flight_log import SUMMARY_METADATA, FlightLogWriter
from a3d.nav.artifacts import load_weight_set
from a3d.nav.engines import NavEngine
from a3d.qon import EPSILON_RAD
from a3d.scheduler.actions import Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.policies import make_policy, profile_mismatch
from a3d.signals import StopRequest, stop_requests
from a3d.timing import TAU_S
from groundstation.allocator import AllocatorKind
from groundstation.regression import load_regression
from groundstation.state_sync import AllocationPolicy, plan_round
from onboard.config import EDGE_WARMUP_S
from onboard.core.command_law import CommandLawConfig
from onboard.core.exit_codes import exit_code_for
from onboard.core.flight_config import FlightConfig
from sim.flight.analysis import (
    DecisionStats,
    drone_summary,
    flight_qon,
    qon_windows,
    summary_metadata_of,
)
from sim.flight.monitor import FlightMonitor
from sim.flight.route_map import route_map_json
from sim.flight.spec import (
    KILLED_EXIT_CODE,
    ONBOARD_KILLED,
    START_SPACING_M,
    DroneSummary,
    FlightSpec,
    FlightSummary,
    kill_target,
)
from sim.flight.virtual_drone import VirtualDrone
from sim.flight.world_view import ground_truth_world
from sim.geometric_pilot import pilot_for
from sim.traces.spec import resolve_trace
from sim.virtual_offload import TraceEdge
from sim.world.camera import DEFAULT_RATE_HZ
from sim.world.route import Route
from sim.world.route_io import load_route

logger = logging.getLogger(__name__)
POSE_HZ = 30.0  # /sim/vehicle_pose, and the runner's end-of-flight checks
STATE_LOG_HZ = 10.0  # /vehicle/state, as the onboard app logs the autopilot's telemetry
NEVER = 2**62


def _drone_events(d: VirtualDrone) -> int:
    times = [d.next_keeper_ns, d.next_frame_ns]
    if d.pending is not None:
        times.append(d.pending[0])
    if d.loop_free_ns is not None:
        times.append(d.loop_free_ns)
    if (wake := d.wake_ns()) is not None:
        times.append(wake)
    return min(times)


def _kill(drones: list[VirtualDrone], part: str, t_ns: int) -> None:
    """A part dies, as ``--kill`` SIGKILLs it in real time, and every drone's log says
    when (``killed_NAME_ns``, the real-time runner's key: ``edge``, ``d0-camera`` ...)."""
    index, kind = kill_target(part, len(drones))
    name = kind if index is None else f"d{index}-{kind}"
    for each in drones:
        each.log.add_flight_metadata({f"killed_{name}_ns": str(t_ns)})
    if index is None:  # the edge: every drone loses its connection
        for d in drones:
            d.edge.alive_until_s = min(d.edge.alive_until_s, ns_to_s(t_ns))
        return
    d = drones[index]
    if kind == "link":
        d.edge.alive_until_s = min(d.edge.alive_until_s, ns_to_s(t_ns))
    elif kind == "camera":
        d.camera_until_ns = min(d.camera_until_ns, t_ns)
    elif kind == "autopilot":
        d.autopilot_until_ns = min(d.autopilot_until_ns, t_ns)
    else:  # the onboard app: nothing commands this drone any more
        d.end(t_ns, ONBOARD_KILLED)


def fly(drones: list[VirtualDrone], spec: FlightSpec, stop: StopRequest | None = None) -> float:
    """Advance every drone in virtual time until each flight has ended; returns the time.
    ``stop``: a user's Ctrl-C or SIGTERM ends every flight there, as in real time."""
    rounds = AllocationPolicy(
        AllocatorKind(spec.allocator), spec.edge_cores, load_regression(), spec.edge_cores
    )
    ids = [d.name for d in drones]
    # (seconds after the first drone's take-off, part), as the real-time runner kills
    kills = sorted(((s_to_ns(after), part) for part, after in spec.kills), reverse=True)
    first = drones[0].monitor

    def next_kill_ns() -> int:
        return first.airborne_ns + kills[-1][0] if kills and first.airborne else NEVER

    tau_ns = s_to_ns(TAU_S)
    t = 0
    next_pose = next_state = 0
    epoch = 0

    def allocate(t_ns: int) -> None:
        nonlocal epoch
        reported = [d.reported_mbit_s for d in drones]
        for d, a in zip(drones, plan_round(ids, reported, rounds, epoch, t_ns), strict=True):
            d.edge.cores = a.enforced_cores
            d.scheduler.on_allocation(a.allocated_cores)
            d.log.write("/edge/allocation", a)
        epoch += 1

    # The edge shares its cores as the drones connect; each app then warms the edge up
    # before take-off and starts offboard once it has the answer (or the deadline
    # passed). Its airframe waits at the start meanwhile, not yet watched.
    allocate(0)
    next_alloc = tau_ns
    start_at = {d.name: d.warm_up(0, EDGE_WARMUP_S) for d in drones}
    while True:
        if stop is not None and stop.why is not None:
            for d in drones:
                d.end(t, f"interrupted ({stop.why})")
        waiting = [d for d in drones if d.started_ns is None and not d.ended]
        active = [d for d in drones if d.started_ns is not None and not d.ended]
        if not active and not waiting:
            return ns_to_s(t)
        t = min(
            [next_alloc, next_pose, next_state, next_kill_ns()]
            + [_drone_events(d) for d in active]
            + [start_at[d.name] for d in waiting]
        )
        for d in active + waiting:
            d.advance(t)
        while next_kill_ns() <= t:
            _kill(drones, kills.pop()[1], t)
        if t >= next_alloc:  # the edge's allocation round, every tau
            allocate(t)
            next_alloc += tau_ns
        for d in waiting:
            if not d.ended and start_at[d.name] <= t:
                d.start(t)
                active.append(d)
        waiting = [d for d in waiting if d.started_ns is None]
        for d in active:
            _drone_step(d, t)
        if t >= next_state:
            for d in active + waiting:
                d.log.write("/vehicle/state", d.pose_msg(t))
            next_state += s_to_ns(1.0 / STATE_LOG_HZ)
        if t >= next_pose:
            for d in active + waiting:
                pose = d.pose_msg(t)
                d.log.write("/sim/vehicle_pose", pose)
                if d.started_ns is not None and d.monitor.on_pose(pose, t):
                    d.end(t, d.monitor.reason)
            next_pose += s_to_ns(1.0 / POSE_HZ)


def _drone_step(d: VirtualDrone, t: int) -> None:
    """Everything due for this drone at ``t``, in the order the app would see it."""
    if d.ended:
        return
    if d.next_frame_ns <= t:
        d.on_frame_time(t)
    if d.pending is not None and d.pending[0] <= t:
        d.on_ready(t)
    if d.next_keeper_ns <= t:
        d.on_keeper(t)
    if d.ended_ns is not None:  # the keeper's tick ended the flight
        return
    if d.loop_free_ns is not None and d.loop_free_ns <= t:
        d.loop_free_ns = None
        d.on_loop(t)
    elif d.waiting_frame_since_ns is not None:
        d.on_wait(t)  # a new frame, or the camera's timeout


def run_virtual_flight(
    spec: FlightSpec,
    engine: NavEngine | None = None,
    route: Route | None = None,
    *,
    interruptible: bool = True,
) -> FlightSummary:
    """``engine``: a navigation model loaded with ``spec.weights`` that the flight borrows
    and leaves open (a study's worker keeps one per process); default: its own.
    ``route``: ``spec.route`` loaded already. ``interruptible``: Ctrl-C and SIGTERM end
    the flight with a summary, as in real time (a study's worker: they are not the
    flight's end, its flight is flown again)."""
    route = route if route is not None else load_route(spec.route)
    final = spec.log_path()
    spec.check_logs(final)
    # from before the first log is opened: a SIGTERM while the world loads ends the
    # flight at its start, with its logs closed and its summary, never half-written
    with stop_requests() if interruptible else contextlib.nullcontext() as stop:
        return _run(spec, engine, route, final, stop)


def _run(
    spec: FlightSpec, engine: NavEngine | None, route: Route, final: Path, stop: StopRequest | None
) -> FlightSummary:
    latency = LatencyModel(
        load_onboard_profile(spec.device_profile), load_edge_profile(spec.edge_profile)
    )
    limit = spec.time_limit(route.length_m)
    drones: list[VirtualDrone] = []
    renderer, appearance, model = ground_truth_world(route, spec, engine)
    # from the manifest, not the engine: a label pilot's flight may carry no model
    model_meta = load_weight_set(spec.weights).log_metadata(spec.weights)
    t_wall = time.monotonic()
    flight = FlightConfig(
        law=CommandLawConfig(
            law=spec.command_law,
            v_max_m_s=spec.v_max_m_s,
            yaw_gain_per_s=spec.yaw_gain_per_s,
        ),
        stall_action="land",  # the onboard app's --on-exit default
    )
    for i in range(spec.drones):
        trace_spec, offset = spec.trace_for(i)
        trace = resolve_trace(trace_spec).shifted(offset)
        start = min(i * START_SPACING_M, max(0.0, route.length_m - 50.0))
        name = f"d{i}"
        log = FlightLogWriter(
            spec.drone_log(final, i),
            overwrite=spec.overwrite,
            monotonic_ns=0,
            rates_hz={"/sim/vehicle_pose": POSE_HZ, "/sim/pose": POSE_HZ},
            metadata={
                "drone_id": name,
                "route": spec.route,
                "policy": spec.policy,
                "clock": "virtual",
                "trace": trace_spec,
                "v_max_m_s": str(spec.v_max_m_s),
                "command_law": spec.command_law,
                "yaw_gain_per_s": str(spec.yaw_gain_per_s),
                "altitude_m": str(spec.altitude_m),
                "seed": str(spec.seed),
                "device_profile": spec.device_profile,
                "edge_profile": spec.edge_profile,
                "pilot": spec.pilot,
                **model_meta,
            },
        )
        log.attach("map.json", "application/json", json.dumps(route_map_json(route)).encode())
        action = Action.parse(spec.action) if spec.action else None
        policy = make_policy(spec.policy, latency=latency, action=action)
        if i == 0 and (warning := profile_mismatch(policy, latency.onboard.name)):
            logger.warning("%s", warning)
        drones.append(
            VirtualDrone(
                name,
                route,
                renderer,
                appearance,
                model,
                latency,
                policy,
                flight,
                TraceEdge(trace, latency),
                start,
                spec.altitude_m,
                FlightMonitor(route, start, limit),
                log,
                DEFAULT_RATE_HZ,
                spec.camera_timeout_s,
                seed=spec.seed * 100 + i,  # the autopilot's --seed of drone i
                log_frames=spec.log_frames or "none",
                trace_name=trace_spec,
                pilot=pilot_for(spec.pilot, route, seed=spec.seed * 100 + i),
            )
        )
    try:
        t_end = fly(drones, spec, stop)
    finally:
        summaries = [_finish(d, spec) for d in drones]
        if engine is None:
            model.close()
    wall = time.monotonic() - t_wall
    summary = FlightSummary.of(spec, summaries)
    summary.spec["virtual_time_s"] = round(t_end, 2)
    summary.spec["wall_time_s"] = round(wall, 2)
    summary.spec["speed_up"] = round(t_end / wall, 1) if wall > 0 else None
    return summary


def _finish(d: VirtualDrone, spec: FlightSpec) -> DroneSummary:
    m = d.monitor
    windows = qon_windows(d.truths, m.end_ns, TAU_S, EPSILON_RAD)
    for w in windows:
        d.log.write("/analysis/qon", w)
    summary = drone_summary(
        m,
        DecisionStats.of(d.applied),
        flight_qon(windows),
        drone_id=d.name,
        spec=spec,
        trace=d.trace_name,
        log_path=d.log.path,
        # as the real-time runner sees a killed app: its process's exit code
        exit_code=KILLED_EXIT_CODE if m.reason == ONBOARD_KILLED else exit_code_for(m.reason),
    )
    # the verdict in the log itself, as the real-time runner's analysis writes it
    d.log.add_metadata(SUMMARY_METADATA, summary_metadata_of(summary))
    d.log.close()
    return summary
