"""One drone of a virtual-time flight: the onboard app's decision loop, event by event.

Every rule is the onboard app's own object, driven with the event's time:

* the decision step (:class:`onboard.core.decision_step.DecisionStep`): the order of an
  iteration (scheduler, frame or camera timeout, probes, decide, submit), as the app's
  loop runs it, with the camera timeout of the flight's spec;
* the scheduler runtime (:class:`onboard.core.scheduler_runtime.SchedulerRuntime`), stepped
  at the first loop iteration at or after its deadline, as the app's loop does;
* the decision ledger and the window's probe plan (:mod:`onboard.core.decision_ledger`);
* offloads through :func:`sim.virtual_offload.offload`: the executor's
  :class:`~onboard.core.edge_fallback.EdgeFallback` and the drone's bandwidth estimator;
* the offboard supervisor (:class:`onboard.core.supervisor.OffboardSupervisor`): the
  setpoint stream on its deadlines, the stale-decision hover, the stall action, the
  lost vehicle link;
* the image as the edge sees it (:mod:`a3d.nav.edge_view`) and the real model, at the
  resolution the weight set serves for the action's (``NavEngine.served_px``).

What real time would supply is simulated: the camera renders the route at its frame
rate (a frame is the pose at its capture time); a decision takes the onboard profile's
latency, or the round trip the trace and the edge profile give; the airframe is the mock
autopilot's multirotor model. A decision's first setpoint goes out the moment it is
ready (the keeper wakes on it), which is when it is applied; its QoN ground truth is
rendered at that pose. Faults (``--kill PART@S``) act as in real time: a dead edge or
link drops the connection, a dead camera stops the frames, a dead autopilot stops its
heartbeat and freezes the airframe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from a3d import msgs
from a3d.clock import NS_PER_S, ns_to_s, s_to_ns
from a3d.flight_log import FlightLogWriter
from a3d.mode_changes import COMMANDED
from a3d.nav.edge_view import EdgeView, edge_view, truth_steering_rad
from a3d.nav.engines import NavEngine
from a3d.qon import EPSILON_RAD
from a3d.scheduler.actions import Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.policies import Policy, observes_complexity
from onboard.core.command_law import Decision
from onboard.core.decision_ledger import (
    BANDWIDTH_PROBE_ACTION,
    BANDWIDTH_PROBE_DEADLINE_S,
    PROBE_HIGH_PX,
    PROBE_LOW_PX,
    DecisionLedger,
    ProbePlan,
)
from onboard.core.decision_step import (
    DecisionStep,
    EndFlight,
    Instruction,
    RunProbes,
    StepConfig,
    StepScheduler,
)
from onboard.core.edge_fallback import EdgeFallback, FallbackConfig
from onboard.core.flight_config import FlightConfig
from onboard.core.observations import complexity_from_probe, link_sample
from onboard.core.scheduler_runtime import SchedulerRuntime
from onboard.core.supervisor import OffboardSupervisor, Telemetry, setpoint_message
from sim.dynamics import Command, Multirotor, State, body_to_ned
from sim.flight.monitor import FlightMonitor
from sim.geometric_pilot import GeometricPilot
from sim.virtual_offload import TraceEdge, VirtualOffload, offload
from sim.world.appearance import Appearance
from sim.world.camera import DronePose
from sim.world.renderer import Renderer
from sim.world.route import Route

HEARTBEAT_S = 1.0  # PX4 sends HEARTBEAT at 1 Hz
FM = msgs.FlightMode


@dataclass
class _Frame:
    sequence: int
    capture_ns: int
    pose: DronePose


@dataclass
class VirtualDrone:
    """One drone's flight, advanced by :func:`sim.flight.virtual_flight.fly`."""

    name: str
    route: Route
    renderer: Renderer
    appearance: Appearance
    engine: NavEngine
    latency: LatencyModel
    policy: Policy
    flight: FlightConfig
    edge: TraceEdge
    start_s_m: float
    altitude_m: float
    monitor: FlightMonitor
    log: FlightLogWriter
    camera_fps: float
    camera_timeout_s: float  # the app's --camera-timeout-s, from the flight's spec
    seed: int = 0
    log_frames: str = "none"
    trace_name: str = ""
    # Decides from the frame's pose instead of the model (``--pilot label``); None: the model.
    pilot: GeometricPilot | None = None
    # A list to record the decision step's instructions in (tests); None: not kept.
    transcript: list[Instruction] | None = None
    scheduler: SchedulerRuntime = field(init=False)
    step: DecisionStep = field(init=False)
    supervisor: OffboardSupervisor = field(init=False)
    ledger: DecisionLedger = field(default_factory=DecisionLedger)
    fallback: EdgeFallback = field(init=False)
    body: Multirotor = field(init=False)
    truths: list[msgs.DecisionTruth] = field(default_factory=list)
    applied: list[msgs.NavDecision] = field(default_factory=list)
    # what the edge last heard of this drone's bandwidth (request headers)
    reported_mbit_s: float = math.nan
    # the loop: when it is next free, and the decision it is waiting for
    loop_free_ns: int | None = 0
    pending: tuple[int, msgs.NavDecision] | None = None
    last_offload_ns: int = -(2**62)
    last_frame_seq: int = 0
    frame: _Frame | None = None
    camera_until_ns: int = 2**62  # a killed camera sends no frame from then on
    waiting_frame_since_ns: int | None = None  # the loop waits for a frame since then
    autopilot_until_ns: int = 2**62  # a killed autopilot: no heartbeat, a frozen airframe
    command: Command = field(default_factory=Command)
    next_keeper_ns: int = 0
    next_frame_ns: int = 0
    started_ns: int | None = None  # when offboard began (None: still warming up)
    ended_ns: int | None = None

    def __post_init__(self) -> None:
        self.scheduler = SchedulerRuntime(self.policy)
        self.step = DecisionStep(
            StepConfig(
                camera_timeout_s=self.camera_timeout_s,
                observes_complexity=observes_complexity(self.policy),
                has_edge=True,
                tau_ns=self.scheduler.tau_ns,
            ),
            self.transcript,
        )
        self.supervisor = OffboardSupervisor(self.flight)
        self.fallback = EdgeFallback(FallbackConfig(), self.latency.local_s)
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

    # -- start and end -----------------------------------------------------------------
    def warm_up(self, t_ns: int, deadline_s: float) -> int:
        """Before take-off, the app's edge warm-up (``OnboardApp._warm_up_edge``): one
        offload of the first frame, waited for up to ``deadline_s``, so the bandwidth
        estimate starts from a real transfer. Returns when offboard may begin."""
        if deadline_s <= 0:
            return t_ns
        a = BANDWIDTH_PROBE_ACTION
        r_px = self.engine.served_px(a.resolution_px)
        view = self._view(self._render(_Frame(0, t_ns, self.pose())), r_px, a.jpeg_quality)
        r = self._send(t_ns, view.jpeg_bytes, r_px, 0.0, deadline_s)
        return t_ns if r.status is None else t_ns + s_to_ns(r.waited_s)

    def start(self, t_ns: int) -> None:
        """Offboard begins (the app's start_offboard): the stream, the loop, the camera."""
        self.started_ns = t_ns
        self.supervisor.start(t_ns, self.altitude_m)
        self._mode(t_ns, FM.FLIGHT_MODE_HOLD, FM.FLIGHT_MODE_OFFBOARD, COMMANDED)
        self.next_keeper_ns = t_ns
        self.next_frame_ns = t_ns
        self.loop_free_ns = t_ns

    @property
    def ended(self) -> bool:
        return self.ended_ns is not None

    def end(self, t_ns: int, reason: str) -> None:
        if self.ended:
            return
        self.monitor.stop(reason, t_ns)
        self.ended_ns = t_ns

    def _mode(
        self, t_ns: int, previous: msgs.FlightMode, current: msgs.FlightMode, reason: str
    ) -> None:
        self.log.write(
            "/vehicle/mode",
            msgs.FlightModeChange(
                timestamp_ns=t_ns, previous=previous, current=current, reason=reason
            ),
        )

    # -- what the camera sees ------------------------------------------------------------
    def pose(self) -> DronePose:
        s = self.body.state
        n, e, d = s.position_ned_m
        return DronePose(n, e, d, s.yaw_rad, s.pitch_rad, s.roll_rad)

    def on_frame_time(self, t_ns: int) -> None:
        """The camera's clock ticks: a new frame of the pose now (if the camera lives)."""
        self.next_frame_ns = t_ns + round(NS_PER_S / self.camera_fps)
        if t_ns >= self.camera_until_ns:
            return
        self.last_frame_seq += 1
        self.frame = _Frame(self.last_frame_seq, t_ns, self.pose())

    def _render(self, f: _Frame) -> np.ndarray:
        return self.renderer.render(f.pose, self.appearance, frame_seed=f.sequence)

    def _view(self, image: np.ndarray, r_px: int, quality: int) -> EdgeView:
        return edge_view(image, r_px, quality, self.engine.crop)

    # -- the decision loop (OnboardApp._decision_loop) -----------------------------------
    def on_loop(self, t_ns: int) -> None:
        """The loop is free at ``t_ns``: an iteration of the decision step begins."""
        sched = self.scheduler
        ins = self.step.loop(
            t_ns,
            commanding=self.supervisor.commanding,
            release_reason=self.supervisor.release_reason,
            scheduler_due=sched.due(t_ns),
        )
        if isinstance(ins, EndFlight):
            self.end(t_ns, ins.reason)
            return
        if isinstance(ins, StepScheduler):
            step = sched.step(t_ns)
            self.log.write("/scheduler/state", step.state)
            self.log.write("/scheduler/action", step.action_msg)
            self.step.stepped(t_ns, step.action)
        self.waiting_frame_since_ns = t_ns
        self.on_wait(t_ns)

    def on_wait(self, t_ns: int) -> None:
        """While the loop waits for a frame: a new one is taken at once; none within the
        camera timeout is a camera fault (three in a row end the flight, else the loop
        begins its next iteration, as the app's does)."""
        assert self.waiting_frame_since_ns is not None
        f = self.frame
        if f is not None and f.sequence > self.step.used_sequence:
            self.waiting_frame_since_ns = None
            self._take(t_ns, f)
        elif t_ns >= self.waiting_frame_since_ns + s_to_ns(self.camera_timeout_s):
            self.waiting_frame_since_ns = None
            detail = f"no frame for {self.camera_timeout_s:g} s"
            if isinstance(out := self.step.camera_timeout(t_ns, detail), EndFlight):
                self.end(t_ns, out.reason)
            else:
                self.on_loop(t_ns)

    def wake_ns(self) -> int | None:
        """When the loop needs the clock next while it waits (its camera timeout)."""
        w = self.waiting_frame_since_ns
        return None if w is None else w + s_to_ns(self.camera_timeout_s)

    def _take(self, t_ns: int, f: _Frame) -> None:
        ins = self.step.frame(t_ns, f.sequence, last_offload_ns=self.last_offload_ns)
        probe = isinstance(ins, RunProbes)
        action = self.step.action
        assert action is not None
        # The pilot decides from the pose: render only where the pixels are used (the
        # model, an offload's JPEG size, a probe, the log), which makes its flights fast.
        image = None
        if self.pilot is None or action.offload or probe or self.log_frames != "none":
            image = self._render(f)
        if image is not None and self.log_frames != "none":
            self.log.write_frame(f.capture_ns, image, self.log_frames)
        if isinstance(ins, RunProbes):
            assert image is not None
            self._probes(t_ns, image, ins.plan)
            ins = self.step.probes_started(t_ns)
        self._decide(ins.now_ns, f, image, ins.action)

    def _probes(self, t_ns: int, image: np.ndarray, plan: ProbePlan) -> None:
        """The window's probes; none delays the decision."""
        if plan.complexity:
            hi = self.engine.infer(image, self.engine.served_px(PROBE_HIGH_PX))
            lo = self.engine.infer(image, self.engine.served_px(PROBE_LOW_PX))
            self.scheduler.on_complexity(
                complexity_from_probe(
                    (hi.steering_rad, hi.collision_prob), (lo.steering_rad, lo.collision_prob)
                )
            )
        if plan.bandwidth:
            # In the background; in a window computed on board nothing reads its outcome
            # before it is known, so it is accounted now, stamped when it is known.
            a = BANDWIDTH_PROBE_ACTION
            r_px = self.engine.served_px(a.resolution_px)
            view = self._view(image, r_px, a.jpeg_quality)
            self._send(t_ns, view.jpeg_bytes, r_px, 0.0, BANDWIDTH_PROBE_DEADLINE_S)

    def _send(
        self, t_ns: int, nbytes: int, resolution_px: int, local_s: float, probe_s: float | None
    ) -> VirtualOffload:
        bw = self.scheduler.bandwidth
        r = offload(
            ns_to_s(t_ns),
            nbytes,
            resolution_px,
            local_s,
            self.fallback,
            bw,
            self.edge,
            probe_deadline_s=probe_s,
        )
        if r.status is not None:
            known_ns = t_ns + s_to_ns(r.waited_s)
            self.last_offload_ns = known_ns
            value = bw.value(t_ns)
            if math.isfinite(value):
                self.reported_mbit_s = value
            self.log.write(
                "/link/sample",
                link_sample(known_ns, r.sample_mbit_s, r.waited_s, nbytes, r.status, r.edge_time_s),
            )
        return r

    def _decide(self, t_ns: int, f: _Frame, image: np.ndarray | None, action: Action) -> None:
        """The executor: this frame under this action; the decision is ready later."""
        d = msgs.NavDecision(
            frame_sequence=f.sequence,
            capture_time_ns=f.capture_ns,
            action=action.to_proto(t_ns, self.policy.name),
        )
        r_px = self.engine.served_px(action.resolution_px)
        local_s = self.latency.local_s(r_px)
        ready_ns = t_ns + s_to_ns(local_s)
        on_edge = False
        if action.offload:
            assert image is not None
            view = self._view(image, r_px, action.jpeg_quality)
            r = self._send(t_ns, view.jpeg_bytes, r_px, local_s, None)
            ready_ns = s_to_ns(r.ready_s)
            d.fallback = r.fallback
            if r.status is not None:
                d.sent_time_ns = t_ns
                d.request_bytes = view.jpeg_bytes
                if math.isfinite(r.received_s):
                    d.received_time_ns = s_to_ns(r.received_s)
            on_edge = r.on_edge
        if self.pilot is not None:  # a perfect perceiver: the frame's pose, not its pixels
            out = self.pilot.decide(f.pose)
        elif on_edge:
            out = self.engine.infer(view.image, r_px)
        else:
            assert image is not None
            out = self.engine.infer(image, r_px)
        d.steering_rad, d.collision_prob = out.steering_rad, out.collision_prob
        d.location = msgs.Location.LOCATION_EDGE if on_edge else msgs.Location.LOCATION_ONBOARD
        d.ready_time_ns = d.timestamp_ns = ready_ns
        self.pending = (ready_ns, d)
        self.loop_free_ns = None

    def on_ready(self, t_ns: int) -> None:
        """The pending decision is out of the executor: to the scheduler and the keeper."""
        assert self.pending is not None
        _, d = self.pending
        self.pending = None
        self.step.ready(t_ns)
        self.scheduler.on_decision(d.steering_rad, d.collision_prob)
        why = self.supervisor.submit(
            Decision(d.steering_rad, d.collision_prob, d.capture_time_ns, d.ready_time_ns), t_ns
        )
        for refused in self.ledger.on_ready(d, not why):
            self.log.write("/nav/decision", refused)
        self.step.submitted(t_ns)
        self.next_keeper_ns = t_ns  # the keeper wakes on a decision
        self.loop_free_ns = t_ns

    # -- the setpoint keeper (FlightController._keep) ------------------------------------
    def on_keeper(self, t_ns: int) -> None:
        alive = t_ns < self.autopilot_until_ns
        heard = (
            t_ns - (t_ns % s_to_ns(HEARTBEAT_S))
            if alive
            else self.autopilot_until_ns - (self.autopilot_until_ns % s_to_ns(HEARTBEAT_S))
        )
        s = self.body.state
        tick = self.supervisor.tick(t_ns, Telemetry(s.altitude_m, heard))
        self.next_keeper_ns = tick.next_wake_ns
        if tick.release_reason:
            self._released(t_ns, tick.stall_action, tick.release_reason)
            return
        sp = tick.setpoint
        self.log.write("/control/setpoint", setpoint_message(t_ns, sp, s.altitude_m))
        vn, ve = body_to_ned(sp.forward_m_s, sp.right_m_s, s.yaw_rad)
        self.command = Command((vn, ve, sp.down_m_s), sp.yaw_rate_rad_s)
        for d in self.ledger.on_setpoint(sp.decision_capture_time_ns, t_ns):
            self.log.write("/nav/decision", d)
            if d.applied_time_ns:
                self._truth(t_ns, d)

    def _released(self, t_ns: int, stall_action: str | None, reason: str) -> None:
        if stall_action is not None:  # the autopilot obeys: Hold or Land
            to = FM.FLIGHT_MODE_HOLD if stall_action == "hold" else FM.FLIGHT_MODE_LAND
            self._mode(t_ns, FM.FLIGHT_MODE_OFFBOARD, to, reason)
            self.command = Command()
        else:  # the vehicle link is lost: nobody knows the mode any more
            self._mode(t_ns, FM.FLIGHT_MODE_OFFBOARD, FM.FLIGHT_MODE_UNKNOWN, reason)
        self.end(t_ns, f"released: {reason}")

    def _truth(self, t_ns: int, d: msgs.NavDecision) -> None:
        """QoN's ideal decision for the scene at the apply time (448 px, JPEG 95;
        :func:`~a3d.nav.edge_view.truth_steering_rad`)."""
        self.applied.append(d)
        if self.pilot is not None:  # the ideal decision is the pilot's own at the apply pose
            truth = self.pilot.decide(self.pose()).steering_rad
        else:
            img = self.renderer.render(self.pose(), self.appearance, frame_seed=d.frame_sequence)
            truth = truth_steering_rad(self.engine, img)
        err = abs(d.steering_rad - truth)
        t = msgs.DecisionTruth(
            timestamp_ns=t_ns,
            capture_time_ns=d.capture_time_ns,
            steering_rad=d.steering_rad,
            truth_steering_rad=truth,
            error_rad=err,
            success=err <= EPSILON_RAD + 1e-12,
        )
        self.truths.append(t)
        self.log.write("/analysis/truth", t)

    # -- the airframe ----------------------------------------------------------------------
    def advance(self, t_ns: int) -> None:
        if t_ns < self.autopilot_until_ns:
            self.body.advance(self.command, ns_to_s(t_ns))

    def pose_msg(self, t_ns: int) -> msgs.VehicleState:
        s = self.body.state
        n, e, d = s.position_ned_m
        vn, ve, vd = s.velocity_ned_m_s
        return msgs.VehicleState(
            timestamp_ns=t_ns,
            position_ned_m=msgs.Vector3(x=n, y=e, z=d),
            velocity_ned_m_s=msgs.Vector3(x=vn, y=ve, z=vd),
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
            yaw_rad=s.yaw_rad,
            yaw_rate_rad_s=s.yaw_rate_rad_s,
            flight_mode=FM.FLIGHT_MODE_OFFBOARD
            if self.started_ns is not None and not self.ended
            else FM.FLIGHT_MODE_HOLD,
            armed=True,
            in_air=True,
            battery_remaining_frac=math.nan,
            sim_time_s=ns_to_s(t_ns),
        )
