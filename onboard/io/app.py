"""The onboard app: camera -> scheduler -> executor -> flight controller, logged.

Life cycle (as uvicorn's server): start-up (log, camera, model, edge link, autopilot
bring-up, offboard), the main loop, and a graceful shutdown on SIGINT/SIGTERM, on the end
of the flight or on a fault, which lands (or holds) the vehicle first and always closes
the log so it can be reviewed.

Decisions are made back to back, as the paper's control loop: the next frame is taken
when the last decision is out, while the flight controller's setpoint keeper streams on
its own. Every tau the scheduler picks the next window's action. A decision is logged
once its first setpoint has gone out, with ``applied_time_ns`` set, so the log holds each
decision's whole timing trail (end-to-end latency = applied - capture).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import time
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zmq.asyncio

from a3d import msgs
from a3d.clock import MonotonicClock
from a3d.device_profile import load_edge_profile, load_onboard_profile
from a3d.errors import A3DError, ConfigError
from a3d.flight_log import BackgroundFlightLog, FlightLogWriter
from a3d.nav.artifacts import load_weight_set
from a3d.nav.engines import load_engine
from a3d.scheduler.latency import DEFAULT_ONBOARD_PROFILE, LatencyModel
from a3d.scheduler.policies import make_policy, observes_complexity, profile_mismatch
from onboard.config import OnboardConfig
from onboard.core.decision_ledger import DecisionLedger, ProbePlan
from onboard.core.decision_step import (
    DecisionStep,
    EndFlight,
    Instruction,
    RunProbes,
    StepConfig,
    StepScheduler,
)
from onboard.core.edge_fallback import FallbackConfig
from onboard.core.exit_codes import exit_code_for
from onboard.core.observations import complexity_from_probe
from onboard.core.scheduler_runtime import SchedulerRuntime
from onboard.io.camera import CameraError, CameraFrame, open_camera
from onboard.io.executor import Executor
from onboard.io.flight import CommandLawConfig, FlightConfig, FlightController
from onboard.io.flight.controller import State
from onboard.io.guarded_task import spawn_guarded
from onboard.io.local_inference import LocalInference
from onboard.io.offload_client import OffloadClient, OffloadClientConfig
from onboard.io.telemetry_log import log_interface, log_vehicle_state, record_topic

log = logging.getLogger(__name__)


@dataclass
class FlightStats:
    ledger: DecisionLedger = field(default_factory=DecisionLedger)
    setpoints: int = 0
    camera_faults: int = 0
    exit_reason: str = ""
    # Per decision: loop time minus camera wait, model and link time (the framework's own).
    overhead_s: list[float] = field(default_factory=list)

    @property
    def decisions(self) -> int:
        return self.ledger.decisions

    @property
    def offloaded(self) -> int:
        return self.ledger.offloaded

    @property
    def fallbacks(self) -> int:
        return self.ledger.fallbacks

    def overhead_ms(self) -> dict[str, str]:
        if not self.overhead_s:
            return {}
        a = np.asarray(self.overhead_s) * 1e3
        return {
            "framework_overhead_ms_p50": f"{np.percentile(a, 50):.3f}",
            "framework_overhead_ms_p95": f"{np.percentile(a, 95):.3f}",
            "framework_overhead_ms_max": f"{a.max():.3f}",
            "decisions": str(self.decisions),
            "exit_reason": self.exit_reason,
        }


class OnboardApp:
    _LOGGER_TASKS = frozenset({"vehicle state", "interface counters"})

    def __init__(self, cfg: OnboardConfig) -> None:
        if cfg.log_frames not in ("png", "jpeg", "none"):
            raise ConfigError(f"--log-frames must be png, jpeg or none, not {cfg.log_frames!r}")
        if cfg.on_exit not in ("land", "hold"):
            raise ConfigError(f"--on-exit must be land or hold, not {cfg.on_exit!r}")
        self.cfg = cfg
        self.clock = MonotonicClock()
        self.stats = FlightStats()
        self._stop = asyncio.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._zctx = zmq.asyncio.Context()
        self.log: BackgroundFlightLog | None = None
        self.fc: FlightController | None = None
        self.client: OffloadClient | None = None
        self.local: LocalInference | None = None
        self.scheduler: SchedulerRuntime | None = None
        self.executor: Executor | None = None
        # A list to record the decision step's instructions in (tests); None: not kept.
        self.transcript: list[Instruction] | None = None

    # -- life cycle --------------------------------------------------------------------
    def stop(self, reason: str) -> None:
        if not self._stop.is_set():
            self.stats.exit_reason = reason
            log.warning("stopping: %s", reason)
            self._stop.set()

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.stop, f"signal {signal.Signals(sig).name}")
        code = 0
        try:
            if await self._start_unless_stopped():
                await self._main()
        except A3DError as exc:
            log.error("%s", exc)
            self.stats.exit_reason = self.stats.exit_reason or str(exc)
            code = 2
        finally:
            await self._shutdown()
        return code or exit_code_for(self.stats.exit_reason)

    async def _start_unless_stopped(self) -> bool:
        """Run the start-up (links, edge warm-up, bring-up) unless a stop comes first: a
        SIGTERM before take-off is answered at once, not after the warm-up's deadline
        and the parameter retries (the shutdown then lands whatever got airborne)."""
        start = asyncio.ensure_future(self._start())
        stopped = asyncio.ensure_future(self._stop.wait())
        try:
            await asyncio.wait([start, stopped], return_when=asyncio.FIRST_COMPLETED)
        finally:
            stopped.cancel()
        if not start.done():
            start.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await start
            log.warning("stopped during start-up (%s)", self.stats.exit_reason)
            return False
        start.result()  # its error, if any
        return not self._stop.is_set()

    async def _start(self) -> None:
        cfg = self.cfg
        weights = load_weight_set(cfg.weights)
        note = weights.resolution_note()
        if note:  # the scheduler's resolutions choose nothing: say so once, and log it
            log.warning("%s", note)
        meta = {
            "drone_id": cfg.drone_id,
            "policy": cfg.policy,
            "camera": cfg.camera,
            "v_max_m_s": str(cfg.v_max_m_s),
            # the command law's settings, so replay can run the same law
            "command_law": cfg.command_law,
            "yaw_gain_per_s": str(cfg.yaw_gain_per_s),
            "altitude_m": str(cfg.altitude_m),
            "device_profile": cfg.device_profile or "",
            **weights.log_metadata(cfg.weights),
            **dict(cfg.metadata),
        }
        self.log = BackgroundFlightLog(
            FlightLogWriter(cfg.log_path, metadata=meta, overwrite=cfg.overwrite)
        )
        for path in cfg.attachments:
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise ConfigError(f"cannot attach {path} to the log: {exc.strerror}") from None
            media = "application/json" if path.suffix == ".json" else "application/octet-stream"
            self.log.attach(path.name, media, data, self.clock.now_ns())
        profile = load_onboard_profile(cfg.device_profile) if cfg.device_profile else None
        self.local = LocalInference(load_engine(cfg.engine, cfg.threads, cfg.weights), profile)
        # Dynamic's expected latencies: the onboard computer's profile (or the default one
        # when none is named) and the edge's.
        latency = LatencyModel(
            profile or load_onboard_profile(DEFAULT_ONBOARD_PROFILE),
            load_edge_profile(cfg.edge_profile),
        )
        policy = make_policy(cfg.policy, action=cfg.fixed_action, latency=latency)
        if warning := profile_mismatch(policy, latency.onboard.name):
            log.warning("%s", warning)
        self.scheduler = SchedulerRuntime(policy, cfg.tau_s)
        if cfg.edge_endpoint:
            client_cfg = OffloadClientConfig.from_key_files(
                cfg.edge_endpoint,
                cfg.drone_id,
                cfg.edge_server_key,
                cfg.client_secret,
                cfg.edge_pub_endpoint,
            )
            self.client = OffloadClient(client_cfg, self._zctx)
            self.client.on_allocation(self._on_allocation)
            await self.client.start()
        self.executor = Executor(
            self.local,
            self.client,
            self.clock,
            FallbackConfig(offload_deadline_s=cfg.offload_deadline_s),
            bandwidth=self.scheduler.bandwidth,
            on_link_sample=self._on_link_sample,
        )
        for topic_name, endpoint in cfg.record:
            self._spawn(self._record(topic_name, endpoint), f"record {topic_name}")
        self.camera = open_camera(cfg.camera)
        await self.camera.start()
        law = CommandLawConfig(
            law=cfg.command_law, v_max_m_s=cfg.v_max_m_s, yaw_gain_per_s=cfg.yaw_gain_per_s
        )
        self.fc = FlightController(FlightConfig(law=law, stall_action=cfg.on_exit))  # type: ignore[arg-type]
        self.fc.on_setpoint.append(self._on_setpoint)
        self.fc.on_mode_change.append(self._on_mode_change)
        await self.fc.connect(cfg.connect_url)
        self._spawn(self._log_vehicle_state(), "vehicle state")
        if cfg.interface:
            self._spawn(self._log_interface(cfg.interface), "interface counters")
        # The first frame before take-off: a camera that does not work keeps us on the ground.
        first = await self.camera.next_frame(timeout_s=max(10.0, cfg.camera_timeout_s))
        await self._warm_up_edge(first)
        if cfg.bring_up:
            await self.fc.bring_up(cfg.altitude_m)
        await self.fc.start_offboard()

    async def _warm_up_edge(self, frame: CameraFrame) -> None:
        """Before take-off, one offload with a generous deadline: the edge starts this
        drone's container and loads the model now rather than on the first decisions,
        and the bandwidth estimate starts from a real transfer."""
        if self.client is None or self.executor is None or self.cfg.edge_warmup_s <= 0:
            return
        if not await self.client.wait_connected(15.0):
            log.warning(
                "edge %s not reachable before take-off (%s): starting on board",
                self.cfg.edge_endpoint,
                self.client.auth_error or "no connection",
            )
            return
        res = await self.executor.probe(
            frame.image, frame.capture_time_ns, deadline_s=self.cfg.edge_warmup_s
        )
        if res is None or not res.ok:
            log.warning("edge warm-up failed: %s", res.detail if res else "not connected")
        else:
            log.info("edge warm: %.0f ms round trip", res.round_trip_ns / 1e6)

    async def _main(self) -> None:
        decide = self._spawn(self._decision_loop(), "decision loop")
        limit = self.cfg.max_flight_s
        waiters = [asyncio.ensure_future(self._stop.wait()), decide]
        done, _ = await asyncio.wait(waiters, timeout=limit, return_when=asyncio.FIRST_COMPLETED)
        if not done:
            self.stop(f"flight time limit {limit:g} s")
        if decide.done() and not decide.cancelled() and decide.exception() is not None:
            raise decide.exception()  # type: ignore[misc]

    async def _cancel(self, tasks: list[asyncio.Task[None]]) -> None:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t

    async def _shutdown(self) -> None:
        # Decisions stop first; the telemetry loggers keep running through the landing,
        # so the log shows the vehicle down and disarmed.
        loggers = [
            t
            for t in self._tasks
            if t.get_name() in self._LOGGER_TASKS or t.get_name().startswith("record ")
        ]
        await self._cancel([t for t in self._tasks if t not in loggers])
        fc = self.fc
        if fc is not None:
            try:
                if fc.state is State.OFFBOARD or (
                    fc.state is State.AIRBORNE and self.cfg.on_exit == "land"
                ):
                    if self.cfg.on_exit == "land":
                        log.info("landing before exit")
                        await fc.land()
                    else:
                        await fc.vehicle.action("hold")
                elif (
                    fc.state is State.RELEASED
                    and fc.vehicle.in_air.value
                    and (fc.flight_mode == msgs.FlightMode.FLIGHT_MODE_LAND)
                ):
                    # Landing by itself (our stall action or a failsafe): command nothing,
                    # but keep logging until it is down, so the log shows the touchdown.
                    log.info("the vehicle is landing by itself: logging until it is down")
                    await fc.wait_landed()
            except A3DError as exc:
                log.error("could not %s on exit: %s", self.cfg.on_exit, exc)
                # a landing the log cannot confirm is a fault (e.g. the link died on the way)
                self.stats.exit_reason = (
                    f"{self.stats.exit_reason}; could not {self.cfg.on_exit}: {exc}"
                )
            finally:
                # The loggers read the vehicle's telemetry: stop them before the link.
                await self._cancel(loggers)
                await fc.shutdown()
        else:
            await self._cancel(loggers)
        with contextlib.suppress(Exception):
            await self.camera.close()
        if self.client is not None:
            await self.client.close()
        if self.local is not None:
            self.local.close()
        if self.log is not None:
            for d in self.stats.ledger.drain():  # ready but never applied
                self.log.write("/nav/decision", d)
            self.log.add_metadata("a3d.onboard", self.stats.overhead_ms())
            self.log.close()
            log.info("flight log: %s", self.log.path)
        self._zctx.term()

    def _spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[None]:
        return spawn_guarded(coro, name, self.stop, self._tasks)

    # -- the decision loop -------------------------------------------------------------
    async def _decision_loop(self) -> None:
        """The iterations of :class:`~onboard.core.decision_step.DecisionStep`, in real time."""
        assert self.scheduler and self.executor and self.fc and self.log
        sched, ex, fc, ledger = self.scheduler, self.executor, self.fc, self.stats.ledger
        step = DecisionStep(
            StepConfig(
                camera_timeout_s=self.cfg.camera_timeout_s,
                observes_complexity=observes_complexity(sched.policy),
                has_edge=self.client is not None,
                tau_ns=sched.tau_ns,
            ),
            self.transcript,
        )
        while not self._stop.is_set():
            t_iter = time.perf_counter()
            now = self.clock.now_ns()
            ins = step.loop(
                now,
                commanding=fc.commanding,
                release_reason=fc.release_reason,
                scheduler_due=sched.due(now),
            )
            if isinstance(ins, EndFlight):
                self.stop(ins.reason)
                return
            if isinstance(ins, StepScheduler):
                s = sched.step(ins.now_ns)
                self.log.write("/scheduler/state", s.state)
                self.log.write("/scheduler/action", s.action_msg)
                ins = step.stepped(ins.now_ns, s.action)
            t_wait = time.perf_counter()
            try:
                frame = await self.camera.next_frame(ins.after_sequence, ins.timeout_s)
            except CameraError as exc:
                # No frame: no decision; the controller's watchdog hovers the drone, and a
                # camera that stays dead ends the flight (landing) instead of hovering on.
                self.stats.camera_faults += 1
                log.warning("%s", exc)
                if isinstance(out := step.camera_timeout(self.clock.now_ns(), str(exc)), EndFlight):
                    self.stop(out.reason)
                    return
                continue
            waited = time.perf_counter() - t_wait
            self._log_frame(frame)
            got = step.frame(
                self.clock.now_ns(), frame.sequence, last_offload_ns=ex.last_offload_ns
            )
            if isinstance(got, RunProbes):  # once a window
                t_probe = time.perf_counter()
                self._probes(frame, got.plan)
                waited += time.perf_counter() - t_probe  # model work, not framework
                got = step.probes_started(self.clock.now_ns())
            d = await ex.decide(frame, got.action, sched.policy.name)
            step.ready(self.clock.now_ns())
            sched.on_decision(d.steering_rad, d.collision_prob)
            for refused in ledger.on_ready(d, fc.submit(d)):
                self.log.write("/nav/decision", refused)
            step.submitted(self.clock.now_ns())
            self.stats.overhead_s.append(time.perf_counter() - t_iter - waited - ex.last_work_s)

    def _probes(self, frame: CameraFrame, plan: ProbePlan) -> None:
        """The window's probes, in the background: complexity, and the link while on board."""
        if plan.complexity:
            self._spawn(self._complexity(frame), "complexity probe")
        if plan.bandwidth:
            self._spawn(self._bandwidth_probe(frame), "bandwidth probe")

    async def _complexity(self, frame: CameraFrame) -> None:
        assert self.local and self.scheduler
        high, low = await self.local.probe(frame.image)
        self.scheduler.on_complexity(
            complexity_from_probe(
                (high.steering_rad, high.collision_prob), (low.steering_rad, low.collision_prob)
            )
        )

    async def _bandwidth_probe(self, frame: CameraFrame) -> None:
        assert self.executor
        await self.executor.probe(frame.image, frame.capture_time_ns)

    def _log_frame(self, frame: CameraFrame) -> None:
        assert self.log
        if self.cfg.log_frames != "none":
            self.log.write_frame(frame.capture_time_ns, frame.image, self.cfg.log_frames)

    # -- callbacks ---------------------------------------------------------------------
    def _on_setpoint(self, sp: msgs.VelocitySetpoint) -> None:
        assert self.log
        self.stats.setpoints += 1
        self.log.write("/control/setpoint", sp)
        for d in self.stats.ledger.on_setpoint(sp.decision_capture_time_ns, sp.timestamp_ns):
            self.log.write("/nav/decision", d)

    def _on_mode_change(self, change: msgs.FlightModeChange) -> None:
        if self.log is not None:
            self.log.write("/vehicle/mode", change)

    def _on_allocation(self, alloc: msgs.EdgeAllocation) -> None:
        if self.scheduler is not None:
            self.scheduler.on_allocation(alloc.allocated_cores)
        if self.log is not None:
            stamped = msgs.EdgeAllocation()
            stamped.CopyFrom(alloc)
            stamped.timestamp_ns = self.clock.now_ns()  # the edge's clock is not ours
            self.log.write("/edge/allocation", stamped)

    def _on_link_sample(self, sample: msgs.LinkSample) -> None:
        if self.log is not None:
            self.log.write("/link/sample", sample)

    async def _log_vehicle_state(self) -> None:
        assert self.fc and self.log
        await log_vehicle_state(self.fc.vehicle, self.log, self.clock)

    async def _log_interface(self, iface: str) -> None:
        assert self.log
        await log_interface(iface, self.log, self.clock)

    async def _record(self, topic_name: str, endpoint: str) -> None:
        assert self.log
        await record_topic(self._zctx, topic_name, endpoint, self.log)


def run_app(cfg: OnboardConfig) -> int:
    t = time.monotonic()
    app = OnboardApp(cfg)
    code = asyncio.run(app.run())
    s = app.stats
    print(
        f"onboard: {s.decisions} decisions ({s.offloaded} on the edge, {s.fallbacks} fell "
        f"back), {s.setpoints} setpoints in {time.monotonic() - t:.1f} s; "
        f"ended: {s.exit_reason or 'done'}; log {cfg.log_path}",
        flush=True,
    )
    return code
