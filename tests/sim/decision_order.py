"""One scripted flight through each harness of the decision step, recording the step's
instructions (:mod:`onboard.core.decision_step`) as each harness executed them:

* the real app: ``OnboardApp._decision_loop`` with the real ``Executor``,
  ``LocalInference`` padded to a profile and ``FlightController`` (on a fake vehicle), a
  camera publishing at a fixed rate and an offload client playing the edge model, all on
  an event loop in virtual time;
* the virtual drone: ``VirtualDrone`` driven by ``sim.flight.virtual_flight.fly``;
* the numerical environment: ``DroneSim``, its first window (where its simplifications
  allow a comparison: its windows are self-contained).

The script: five scheduler windows (an offload window with the complexity probe and
decisions faster than the camera, so the loop waits for frames; two on board, the second
with the bandwidth probe; another offload window; one on board) and the camera killed
in the fourth, so the loop times out until the third fault ends the flight, stepping the
scheduler in between. Latencies are chosen so that no decision is ready within a
microsecond of a frame (the harnesses' clocks round differently at the nanosecond).
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a3d import msgs
from a3d.clock import NS_PER_S
from a3d.device_profile import EdgeProfile, OnboardProfile
from a3d.flight_log import FlightLogWriter
from a3d.nav.edge_view import decode_gray_jpeg, edge_view
from a3d.nav.engines import NavEngine, NavOutput
from a3d.nav.preprocess import CENTRE_SQUARE
from a3d.scheduler.actions import Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.observation import SchedulerObservation
from onboard.config import OnboardConfig
from onboard.core.command_law import CommandLawConfig
from onboard.core.decision_step import (
    Decide,
    EndFlight,
    Instruction,
    RunProbes,
    Submit,
    WaitFrame,
)
from onboard.core.edge_fallback import FallbackConfig, OffloadStatus, expires
from onboard.core.flight_config import FlightConfig
from onboard.core.scheduler_runtime import SchedulerRuntime
from onboard.io.app import OnboardApp
from onboard.io.camera.base import CameraFrame, CameraSource
from onboard.io.executor import Executor
from onboard.io.flight import FlightController
from onboard.io.local_inference import LocalInference
from onboard.io.offload_client import OffloadResult
from sim.flight.monitor import FlightMonitor
from sim.flight.spec import FlightSpec
from sim.flight.virtual_drone import VirtualDrone
from sim.flight.virtual_flight import fly
from sim.traces.spec import resolve_trace
from sim.virtual_offload import EdgeModel, TraceEdge
from sim.world.route_io import parse_route
from tests.hil.test_flight import ROUTE
from tests.mocks.fake_vehicle import FakeVehicle
from tests.mocks.virtual_time import InlineExecutor, LoopClock, run_virtual
from train.scheduler.drone_sim import DroneSim, SimConfig
from train.scheduler.synthetic_table import make_synthetic_table

FPS = 15.0
FRAME_NS = round(NS_PER_S / FPS)  # the virtual camera's period, in whole nanoseconds
ONBOARD = OnboardProfile("order", {448: 0.61, 224: 0.27, 112: 0.043})
LATENCY = LatencyModel(
    ONBOARD, EdgeProfile("order", (1.0,), {r: (0.004,) for r in (448, 224, 112)}), rtt_s=0.012
)
TRACE = "const:40"
CAMERA_TIMEOUT_S = 0.5
KILL_CAMERA_S = 19.2  # after the drone is airborne, as --kill counts in both clocks
WINDOWS = (
    Action(112, True, 60),
    Action(448, False),
    Action(224, False),
    Action(112, True, 10),
    Action(448, False),
)
IMAGE = np.random.default_rng(1).integers(0, 255, (240, 320), dtype=np.uint8)
LONG_ROUTE: dict[str, Any] = {
    **ROUTE,
    "name": "order_straight",
    "centreline": [{"type": "straight", "length_m": 200}],
}


class ScriptedPolicy:
    """The scheduler's actions, window by window; it observes EIE's c (so it probes)."""

    name = "scripted"
    encoding = "eie"

    def __init__(self) -> None:
        self.steps = 0

    def act(self, observation: SchedulerObservation) -> Action:
        self.steps += 1
        return WINDOWS[min(self.steps, len(WINDOWS)) - 1]


class StraightEngine:
    """Straight ahead, no obstacle: the flight follows the straight route to its end."""

    crop = CENTRE_SQUARE

    def served_px(self, requested_px: int) -> int:
        return requested_px  # the project's three resolutions, each as asked

    def infer(self, image: np.ndarray, resolution_px: int) -> NavOutput:
        return NavOutput(0.0, 0.0)

    def close(self) -> None:
        pass


class StillRenderer:
    def render(self, pose: object, appearance: object, frame_seed: int = 0) -> np.ndarray:
        return IMAGE


def flight_config() -> FlightConfig:
    spec = FlightSpec()
    law = CommandLawConfig(v_max_m_s=spec.v_max_m_s, yaw_gain_per_s=spec.yaw_gain_per_s)
    return FlightConfig(law=law, stall_action="land")


class EdgeClient:
    """The real path's offload client: the network and the edge played from an edge
    model, the edge's answer from ``engine`` (the expiry check is the client's own, from
    onboard.core.edge_fallback)."""

    def __init__(self, edge: EdgeModel, clock: LoopClock, engine: NavEngine) -> None:
        self.edge = edge
        self.clock = clock
        self.engine = engine
        self.seq = 0
        self.auth_error: str | None = None

    @property
    def connected(self) -> bool:
        return self.edge.connected(self.clock.now_ns() / NS_PER_S)

    async def wait_connected(self, timeout_s: float) -> bool:
        return self.connected

    async def offload(
        self,
        jpeg: bytes,
        *,
        resolution_px: int,
        jpeg_quality: int,
        capture_time_ns: int,
        deadline_ns: int,
        bandwidth_mbit_s: float = math.nan,
    ) -> OffloadResult:
        self.seq += 1
        now = self.clock.now_ns()
        if expires(deadline_ns, now, len(jpeg), bandwidth_mbit_s):
            return OffloadResult(OffloadStatus.EXPIRED, None, self.seq, 0, 0, 0)
        round_trip_s, edge_s, served = self.edge.round_trip(
            now / NS_PER_S, len(jpeg), resolution_px
        )
        if now + round(round_trip_s * NS_PER_S) > deadline_ns:
            await asyncio.sleep((deadline_ns - now) / NS_PER_S)
            return OffloadResult(OffloadStatus.TIMEOUT, None, self.seq, now, 0, len(jpeg))
        await asyncio.sleep(round_trip_s)
        reply = msgs.OffloadReply(sequence=self.seq, inference_time_ns=round(edge_s * NS_PER_S))
        status = OffloadStatus.OK
        if served:
            decoded = decode_gray_jpeg(jpeg)
            assert decoded is not None
            out = self.engine.infer(decoded, resolution_px)
            reply.steering_rad, reply.collision_prob = out.steering_rad, out.collision_prob
        else:
            reply.error = msgs.OffloadReply.ERROR_OVERLOADED  # a share of 0 cores
            status = OffloadStatus.EDGE_ERROR
        return OffloadResult(status, reply, self.seq, now, self.clock.now_ns(), len(jpeg))


class ClockedCamera(CameraSource):
    """Frames of :data:`IMAGE` every :data:`FRAME_NS` from ``start_ns`` (sequence 1 on),
    none from ``until_ns``: the virtual flight's camera, and its kill."""

    camera_id = "order"

    def __init__(self, clock: LoopClock, start_ns: int, until_ns: int) -> None:
        super().__init__()
        self.clock = clock
        self.start_ns = start_ns
        self.until_ns = until_ns
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        k = 0
        while (t_ns := self.start_ns + k * FRAME_NS) < self.until_ns:
            if (wait := t_ns / NS_PER_S - loop.time()) > 0:
                await asyncio.sleep(wait)
            await self._publish(CameraFrame(IMAGE, self.clock.now_ns(), k + 1, self.camera_id))
            k += 1

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()


class RecordingLog:
    def __init__(self) -> None:
        self.records: list[tuple[str, object]] = []

    def write(self, topic: str, msg: object) -> None:
        self.records.append((topic, msg))

    def write_frame(self, *args: object) -> None:
        pass


@dataclass
class VirtualRun:
    transcript: list[Instruction]
    start_ns: int  # offboard began (the loop's first iteration)
    camera_killed_ns: int  # the kill: KILL_CAMERA_S after the drone was airborne
    edge_cores: float  # what the edge's allocation gave the drone
    log_path: Path


def virtual_flight(tmp: Path) -> VirtualRun:
    route = parse_route(LONG_ROUTE)
    spec = FlightSpec(
        clock="virtual",
        traces=(TRACE,),
        kills=(("camera", KILL_CAMERA_S),),
        camera_timeout_s=CAMERA_TIMEOUT_S,
        log=tmp / "virtual.mcap",
    )
    transcript: list[Instruction] = []
    d = VirtualDrone(
        "d0",
        route,
        StillRenderer(),  # type: ignore[arg-type]
        None,  # type: ignore[arg-type]
        StraightEngine(),  # type: ignore[arg-type]
        LATENCY,
        ScriptedPolicy(),
        flight_config(),
        TraceEdge(resolve_trace(TRACE), LATENCY),
        0.0,
        spec.altitude_m,
        FlightMonitor(route, 0.0, 60.0),
        FlightLogWriter(spec.log_path(), monotonic_ns=0),
        FPS,
        spec.camera_timeout_s,
        transcript=transcript,
    )
    try:
        fly([d], spec)
    finally:
        d.log.close()
    assert d.started_ns is not None and d.monitor.airborne
    killed_ns = d.monitor.airborne_ns + round(KILL_CAMERA_S * NS_PER_S)
    return VirtualRun(transcript, d.started_ns, killed_ns, d.edge.cores, spec.log_path())


@dataclass
class AppRun:
    transcript: list[Instruction]
    start_ns: int
    log: list[tuple[str, object]]


def app_flight(virtual: VirtualRun) -> AppRun:
    """The real decision loop, with the virtual flight's edge share and camera kill."""

    async def main() -> AppRun:
        clock = LoopClock(asyncio.get_running_loop())
        app = OnboardApp(OnboardConfig(camera_timeout_s=CAMERA_TIMEOUT_S, log_frames="none"))
        app.clock = clock  # type: ignore[assignment]
        app.transcript = []
        app.scheduler = SchedulerRuntime(ScriptedPolicy())
        app.local = LocalInference(StraightEngine(), ONBOARD)  # type: ignore[arg-type]
        app.local._pool = InlineExecutor()  # the model's thread would take real time
        edge = TraceEdge(resolve_trace(TRACE), LATENCY)
        edge.cores = virtual.edge_cores
        app.client = EdgeClient(edge, clock, StraightEngine())  # type: ignore[assignment,arg-type]
        app.executor = Executor(
            app.local, app.client, clock, FallbackConfig(), bandwidth=app.scheduler.bandwidth
        )
        log = RecordingLog()
        app.log = log  # type: ignore[assignment]
        app.fc = FlightController(flight_config(), clock=clock, vehicle=FakeVehicle(clock))
        app.fc.on_setpoint.append(app._on_setpoint)
        await app.fc.connect("fake://")
        await app.fc.start_offboard()
        # The virtual flight starts offboard the moment the warm-up's answer is in.
        await app._warm_up_edge(CameraFrame(IMAGE, clock.now_ns(), 0, "order"))
        start = clock.now_ns()
        app.camera = ClockedCamera(
            clock, start, start + virtual.camera_killed_ns - virtual.start_ns
        )
        await app.camera.start()
        try:
            await app._decision_loop()
        finally:
            await app.camera.close()
            await app.fc.shutdown()
            app.local.close()
        return AppRun(app.transcript, start, log.records)

    return run_virtual(main())


def env_first_window(edge_cores: float) -> list[Instruction]:
    """The environment's first window under the script's first action, every iteration
    reported to the decision step; the table's JPEG sizes are those of :data:`IMAGE`."""
    table = make_synthetic_table(0, flights=1, duration_s=60.0, fps=FPS, eval_flights=0)
    for a in (*WINDOWS, Action(448, True, 95)):
        if a.offload:
            table.jpeg_bytes[:, a.index] = edge_view(
                IMAGE, a.resolution_px, a.jpeg_quality
            ).jpeg_bytes
    sim = DroneSim(table, SimConfig(LATENCY))
    sim.reset(300, resolve_trace(TRACE), 0.0, warmup=True)
    sim.check_order = True
    sim.transcript = transcript = []
    sim.step(WINDOWS[0].index, edge_cores)
    return transcript


def normal(
    transcript: list[Instruction], start_ns: int, *, first_sequence: int | None = None
) -> list[tuple[Any, ...]]:
    """Each instruction as (kind, time after ``start_ns``, what it names), with frame
    sequences counted from ``first_sequence`` and the camera's own words left out."""

    def seq(s: int) -> int:
        return s if first_sequence is None or s < 0 else s - first_sequence

    out: list[tuple[Any, ...]] = []
    for ins in transcript:
        kind = type(ins).__name__
        t = ins.now_ns - start_ns
        if isinstance(ins, WaitFrame):
            out.append((kind, t, seq(ins.after_sequence), ins.timeout_s))
        elif isinstance(ins, RunProbes):
            out.append((kind, t, seq(ins.sequence), ins.plan))
        elif isinstance(ins, Decide):
            out.append((kind, t, seq(ins.sequence), ins.action.index))
        elif isinstance(ins, Submit):
            out.append((kind, t, seq(ins.sequence)))
        elif isinstance(ins, EndFlight):
            out.append((kind, t, ins.reason.split(":")[0]))
        else:
            out.append((kind, t))
    return out
