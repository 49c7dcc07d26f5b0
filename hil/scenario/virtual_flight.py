"""``a3d hil run --clock virtual``: the same flight in one process, in virtual time.

The pure cores of the real-time flight run here unchanged: the renderer and the real
model on every frame, the onboard scheduler runtime and profiler, DroNet's command law,
the multirotor model of the mock autopilot, and (for several drones) the edge's
allocator. What takes time in the real flight is drawn from the device profiles and the
bandwidth trace instead, with the onboard executor's rules:

* on board: the onboard profile's latency at the resolution;
* offload: round trip + the JPEG's real size through the trace (integrated, so the rate
  may change mid-transfer) + the edge profile at the drone's allocated cores; slower
  than the deadline (the onboard latency at that resolution): the frame runs on board
  after the deadline; two such timeouts in a row: on board for the next 2 s.

A decision made on the frame captured at ``t`` steers the drone from ``t + latency``; the
next frame is taken then (back to back). QoN's ground truth is rendered at the pose of
each apply time. Nothing sleeps: a 100 s flight takes seconds.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from a3d import msgs
from a3d.device_profile import load_edge_profile, load_onboard_profile
from a3d.flight_log import FlightLogWriter
from a3d.nav.edge_view import edge_view
from a3d.nav.engines import NavEngine
from a3d.qon import EPSILON_RAD, windowed_qon
from a3d.scheduler.actions import Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.policies import Policy, make_policy
from groundstation.allocator import allocate
from groundstation.regression import load_regression
from hil.dynamics import Command, Multirotor, State, body_to_ned
from hil.link.trace_spec import resolve_trace
from hil.scenario.monitor import FlightMonitor
from hil.scenario.runner import route_map_json
from hil.scenario.spec import START_SPACING_M, DroneSummary, FlightSpec, FlightSummary
from hil.scenario.world_view import ground_truth_world
from hil.traces.trace import BandwidthTrace
from hil.world.appearance import Appearance
from hil.world.camera import DronePose
from hil.world.renderer import Renderer
from hil.world.route import Route
from hil.world.route_io import load_route
from onboard.flight.command_law import CommandLaw, CommandLawConfig, Decision
from onboard.profiler import complexity_from_probe
from onboard.scheduler_runtime import SchedulerRuntime

NS = 1_000_000_000
KEEPER_HZ = 30.0
POSE_LOG_HZ = 20.0
EDGE_BACKOFF_S = 2.0
FAILURES_BEFORE_BACKOFF = 2


def _ns(t_s: float) -> int:
    return round(t_s * NS)


@dataclass
class _Pending:
    ready_s: float
    decision: msgs.NavDecision


@dataclass
class VirtualDrone:
    """One drone's flight, advanced by :func:`fly` in lockstep with the others."""

    name: str
    route: Route
    trace: BandwidthTrace
    trace_name: str
    renderer: Renderer
    appearance: Appearance
    engine: NavEngine
    latency: LatencyModel
    policy: Policy
    law: CommandLaw
    start_s_m: float
    altitude_m: float
    monitor: FlightMonitor
    log: FlightLogWriter
    seed: int = 0
    scheduler: SchedulerRuntime = field(init=False)
    body: Multirotor = field(init=False)
    edge_cores: float = 0.0  # what the container gets
    told_cores: float = 0.0  # what the drone is told
    next_capture_s: float = 0.0
    pending: _Pending | None = None
    frame_seq: int = 0
    failures: int = 0
    skip_until_s: float = -math.inf
    last_offload_s: float = -math.inf
    truths: list[msgs.DecisionTruth] = field(default_factory=list)
    decisions: list[msgs.NavDecision] = field(default_factory=list)
    _probed_step_ns: int = -1

    def __post_init__(self) -> None:
        self.scheduler = SchedulerRuntime(self.policy, 5.0)
        p = self.route.pose_at(self.start_s_m)
        # Virtual flights start at flight altitude: take-off is the autopilot's business.
        self.body = Multirotor(
            seed=self.seed,
            state=State(
                position_ned_m=(p.north_m, p.east_m, -self.altitude_m),
                yaw_rad=p.heading_rad,
                on_ground=False,
            ),
        )

    # -- what the camera and the model see ---------------------------------------------
    def pose(self) -> DronePose:
        s = self.body.state
        n, e, d = s.position_ned_m
        return DronePose(n, e, d, s.yaw_rad, s.pitch_rad, s.roll_rad)

    def frame(self) -> np.ndarray:
        self.frame_seq += 1
        return self.renderer.render(self.pose(), self.appearance, frame_seed=self.frame_seq)

    def infer(self, image: np.ndarray, action: Action) -> tuple[float, float, int]:
        """(steering, collision, JPEG bytes) of the model on this frame under ``action``."""
        if not action.offload:
            out = self.engine.infer(image, action.resolution_px)
            return out.steering_rad, out.collision_prob, 0
        view = edge_view(image, action.resolution_px, action.jpeg_quality)
        out = self.engine.infer(view.image, action.resolution_px)
        return out.steering_rad, out.collision_prob, view.jpeg_bytes

    # -- events ------------------------------------------------------------------------
    def scheduler_tick(self, t_s: float) -> None:
        sched = self.scheduler
        if sched.due(_ns(t_s)):
            step = sched.step(_ns(t_s))
            self.log.write("/scheduler/state", step.state)
            self.log.write("/scheduler/action", step.action_msg)

    def capture(self, t_s: float) -> None:
        """Take a frame at ``t_s`` and work out its decision and when it will be ready."""
        sched = self.scheduler
        assert sched.current is not None
        action = sched.current.action
        image = self.frame()
        if sched.current.state.timestamp_ns != self._probed_step_ns:
            self._probed_step_ns = sched.current.state.timestamp_ns
            self._probes(image, t_s, action)
        local_s = self.latency.local_s(action.resolution_px)
        fallback = msgs.NavDecision.Fallback.FALLBACK_NONE
        location = msgs.Location.LOCATION_ONBOARD
        steer, coll, nbytes = self.infer(image, action)
        sent = received = 0
        if action.offload:
            if t_s < self.skip_until_s:
                fallback, done = msgs.NavDecision.Fallback.FALLBACK_EDGE_ABSENT, t_s + local_s
            else:
                back = self._round_trip_s(t_s, nbytes, action.resolution_px)
                sent = _ns(t_s)
                if back > local_s:  # the deadline: on board after it
                    fallback = msgs.NavDecision.Fallback.FALLBACK_EDGE_LATE
                    done = t_s + local_s + local_s
                    self.failures += 1
                    if self.failures >= FAILURES_BEFORE_BACKOFF:
                        self.skip_until_s, self.failures = t_s + local_s + EDGE_BACKOFF_S, 0
                    self.scheduler.bandwidth.on_failure(nbytes, local_s, _ns(t_s + local_s))
                elif self.edge_cores <= 0:  # the edge's error reply: no cores for us
                    fallback = msgs.NavDecision.Fallback.FALLBACK_EDGE_ERROR
                    done = t_s + back + local_s
                else:
                    done = t_s + back
                    received = _ns(done)
                    location = msgs.Location.LOCATION_EDGE
                    self.failures = 0
                    self._transfer(t_s, nbytes, back, action.resolution_px)
            if fallback != msgs.NavDecision.Fallback.FALLBACK_NONE:
                steer, coll, _ = self.infer(image, Action(action.resolution_px, False))
        else:
            done = t_s + local_s
        d = msgs.NavDecision(
            timestamp_ns=_ns(done),
            frame_sequence=self.frame_seq,
            steering_rad=steer,
            collision_prob=coll,
            capture_time_ns=_ns(t_s),
            sent_time_ns=sent,
            received_time_ns=received,
            ready_time_ns=_ns(done),
            action=action.to_proto(_ns(t_s), self.policy.name),
            location=location,
            fallback=fallback,
            request_bytes=nbytes,
        )
        self.pending = _Pending(done, d)

    def _round_trip_s(self, t_s: float, nbytes: int, resolution_px: int) -> float:
        cores = self.edge_cores
        edge = self.latency.edge_compute_s(resolution_px, cores) if cores > 0 else 0.0
        return self.trace.transfer_end(t_s, nbytes * 8e-6) - t_s + self.latency.rtt_s + edge

    def _transfer(self, t_s: float, nbytes: int, back_s: float, resolution_px: int) -> None:
        edge = (
            self.latency.edge_compute_s(resolution_px, self.edge_cores)
            if self.edge_cores > 0
            else 0.0
        )
        t_end = t_s + back_s
        sample = self.scheduler.bandwidth.on_transfer(nbytes, back_s, edge, _ns(t_end))
        self.last_offload_s = t_end
        self.log.write(
            "/link/sample",
            msgs.LinkSample(
                timestamp_ns=_ns(t_end),
                bandwidth_mbit_s=sample,
                rtt_s=back_s,
                loss_frac=math.nan,
                source="transfer",
                bytes=nbytes,
            ),
        )

    def _probes(self, image: np.ndarray, t_s: float, action: Action) -> None:
        hi = self.engine.infer(image, 448)
        lo = self.engine.infer(image, 112)
        self.scheduler.on_complexity(
            complexity_from_probe(
                (hi.steering_rad, hi.collision_prob), (lo.steering_rad, lo.collision_prob)
            )
        )
        if not action.offload and t_s - self.last_offload_s > 5.0 and self.edge_cores > 0:
            # The bandwidth probe of the onboard app: one 448 px / q95 frame to the edge.
            _, _, nbytes = self.infer(image, Action(448, True, 95))
            back = self._round_trip_s(t_s, nbytes, 448)
            if back < 5.0:
                self._transfer(t_s, nbytes, back, 448)

    def apply(self, t_s: float) -> None:
        """The pending decision is ready: the command law takes it, the log records it,
        and its ground truth is rendered at this pose."""
        assert self.pending is not None
        d = self.pending.decision
        self.pending = None
        now = _ns(t_s)
        self.law.update(
            Decision(d.steering_rad, d.collision_prob, d.capture_time_ns, d.ready_time_ns), now
        )
        d.applied_time_ns = now
        self.scheduler.on_decision(d.steering_rad, d.collision_prob)
        self.decisions.append(d)
        self.log.write("/nav/decision", d)
        truth = self.infer(self.frame(), Action(448, True, 95))[0]
        err = abs(d.steering_rad - truth)
        t = msgs.DecisionTruth(
            timestamp_ns=now,
            capture_time_ns=d.capture_time_ns,
            steering_rad=d.steering_rad,
            truth_steering_rad=truth,
            error_rad=err,
            success=err <= EPSILON_RAD + 1e-12,
        )
        self.truths.append(t)
        self.log.write("/analysis/truth", t)
        self.next_capture_s = t_s

    def keeper(self, t_s: float) -> Command:
        s = self.body.state
        sp = self.law.setpoint(_ns(t_s), s.altitude_m, self.altitude_m)
        vn, ve = body_to_ned(sp.forward_m_s, sp.right_m_s, s.yaw_rad)
        self.log.write(
            "/control/setpoint",
            msgs.VelocitySetpoint(
                timestamp_ns=_ns(t_s),
                forward_m_s=sp.forward_m_s,
                right_m_s=sp.right_m_s,
                down_m_s=sp.down_m_s,
                yaw_rate_rad_s=sp.yaw_rate_rad_s,
                decision_capture_time_ns=sp.decision_capture_time_ns,
                hover=sp.hover,
            ),
        )
        return Command((vn, ve, sp.down_m_s), sp.yaw_rate_rad_s)

    def pose_msg(self, t_s: float) -> msgs.VehicleState:
        s = self.body.state
        n, e, d = s.position_ned_m
        vn, ve, vd = s.velocity_ned_m_s
        return msgs.VehicleState(
            timestamp_ns=_ns(t_s),
            position_ned_m=msgs.Vector3(x=n, y=e, z=d),
            velocity_ned_m_s=msgs.Vector3(x=vn, y=ve, z=vd),
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
            yaw_rad=s.yaw_rad,
            yaw_rate_rad_s=s.yaw_rate_rad_s,
            flight_mode=msgs.FlightMode.FLIGHT_MODE_OFFBOARD,
            armed=True,
            in_air=True,
            battery_remaining_frac=math.nan,
            sim_time_s=t_s,
        )


def fly(drones: list[VirtualDrone], spec: FlightSpec) -> float:
    """Advance every drone in virtual time until each flight has ended; returns the time."""
    regression = load_regression()
    t = 0.0
    dt = 1.0 / KEEPER_HZ
    next_alloc = 0.0
    next_pose_log = 0.0
    commands = {d.name: Command() for d in drones}
    while True:
        active = [d for d in drones if not d.monitor.ended]
        if not active:
            return t
        if t >= next_alloc:  # the edge's allocation round, every tau
            b = np.array([d.scheduler.bandwidth.value(_ns(t)) for d in drones])
            b = np.where(np.isfinite(b), b, 10.0)  # the edge's --unknown-bandwidth default
            alloc = allocate(spec.allocator, b, regression, spec.edge_cores)
            for i, d in enumerate(drones):
                d.told_cores = float(alloc.told_cores[i])
                d.edge_cores = float(alloc.enforced_cores[i])
                d.scheduler.on_allocation(d.told_cores)
                d.log.write(
                    "/edge/allocation",
                    msgs.EdgeAllocation(
                        timestamp_ns=_ns(t),
                        drone_id=d.name,
                        allocated_cores=d.told_cores,
                        enforced_cores=d.edge_cores,
                        total_cores=spec.edge_cores,
                        allocator=spec.allocator,
                        bandwidth_mbit_s=float(b[i]),
                    ),
                )
            next_alloc += 5.0
        log_pose = t >= next_pose_log
        if log_pose:
            next_pose_log += 1.0 / POSE_LOG_HZ
        for d in active:
            d.scheduler_tick(t)
            # Decisions that came out during the last tick are applied now (the keeper
            # wakes on a decision: its first setpoint is within one tick of ready).
            if d.pending is not None and d.pending.ready_s <= t:
                d.apply(t)
            if d.pending is None and d.next_capture_s <= t:
                d.capture(t)
            commands[d.name] = d.keeper(t)
            pose = d.pose_msg(t)
            d.monitor.on_pose(pose, _ns(t))
            if log_pose:
                d.log.write("/sim/vehicle_pose", pose)
        t += dt
        for d in active:
            d.body.advance(commands[d.name], t)


def run_virtual_flight(spec: FlightSpec) -> FlightSummary:
    route = load_route(spec.route)
    latency = LatencyModel(
        load_onboard_profile(spec.device_profile), load_edge_profile(spec.edge_profile)
    )
    final = spec.log_path()
    limit = spec.time_limit(route.length_m)
    drones: list[VirtualDrone] = []
    renderer, appearance, engine = ground_truth_world(route, spec)
    t_wall = time.monotonic()
    for i in range(spec.drones):
        trace_spec, offset = spec.trace_for(i)
        trace = resolve_trace(trace_spec).shifted(offset)
        start = min(i * START_SPACING_M, max(0.0, route.length_m - 50.0))
        name = f"d{i}"
        path = final if spec.drones == 1 else final.with_name(f"{final.stem}-{name}.mcap")
        log = FlightLogWriter(
            path,
            monotonic_ns=0,
            metadata={
                "drone_id": name,
                "route": spec.route,
                "policy": spec.policy,
                "clock": "virtual",
                "trace": trace_spec,
                "v_max_m_s": str(spec.v_max_m_s),
                "seed": str(spec.seed),
                "device_profile": spec.device_profile,
                "edge_profile": spec.edge_profile,
            },
        )
        log.attach("map.json", "application/json", json.dumps(route_map_json(route)).encode())
        action = Action.parse(spec.action) if spec.action else None
        law = CommandLaw(
            CommandLawConfig(v_max_m_s=spec.v_max_m_s, yaw_gain_per_s=spec.yaw_gain_per_s)
        )
        drones.append(
            VirtualDrone(
                name,
                route,
                trace,
                trace_spec,
                renderer,
                appearance,
                engine,
                latency,
                make_policy(spec.policy, latency=latency, action=action),
                law,
                start,
                spec.altitude_m,
                FlightMonitor(route, start, limit),
                log,
                seed=spec.seed * 100 + i,  # the autopilot's --seed of drone i
            )
        )
    try:
        t_end = fly(drones, spec)
    finally:
        summaries = [_finish(d, spec) for d in drones]
        engine.close()
    wall = time.monotonic() - t_wall
    summary = FlightSummary.of(spec, summaries)
    summary.spec["virtual_time_s"] = round(t_end, 2)
    summary.spec["wall_time_s"] = round(wall, 2)
    summary.spec["speed_up"] = round(t_end / wall, 1) if wall > 0 else None
    return summary


def _finish(d: VirtualDrone, spec: FlightSpec) -> DroneSummary:
    m = d.monitor
    applied = d.decisions
    qons: list[float] = []
    if d.truths:
        t0 = d.truths[0].timestamp_ns
        end = max(m.end_ns, d.truths[-1].timestamp_ns + 1)
        qons = list(
            windowed_qon(
                [(t.timestamp_ns - t0) / NS for t in d.truths],
                [t.steering_rad for t in d.truths],
                [t.truth_steering_rad for t in d.truths],
                0.0,
                (end - t0) / NS,
            )
        )
        for k, q in enumerate(qons):
            d.log.write(
                "/analysis/qon",
                msgs.QonWindow(
                    timestamp_ns=t0 + _ns(5.0 * (k + 1)),
                    window_start_ns=t0 + _ns(5.0 * k),
                    qon=q,
                    epsilon_rad=EPSILON_RAD,
                ),
            )
    lat = np.array([(x.applied_time_ns - x.capture_time_ns) / 1e6 for x in applied])
    n = len(applied)
    duration = (m.end_ns - m.airborne_ns) / NS if m.end_ns else 0.0
    d.log.close()
    return DroneSummary(
        drone_id=d.name,
        route=spec.route,
        policy=spec.policy,
        trace=d.trace_name,
        completed=m.completed,
        outcome=m.outcome,
        end_reason=m.reason,
        distance_m=m.distance_m,
        duration_s=duration,
        decisions=n,
        qon=float(np.mean(qons)) if qons else 0.0,
        latency_ms_p50=float(np.percentile(lat, 50)) if n else math.nan,
        latency_ms_p95=float(np.percentile(lat, 95)) if n else math.nan,
        offload_ratio=(
            sum(x.location == msgs.Location.LOCATION_EDGE for x in applied) / n if n else 0.0
        ),
        fallbacks=sum(x.fallback != msgs.NavDecision.Fallback.FALLBACK_NONE for x in applied),
        log_path=str(d.log.path),
    )
