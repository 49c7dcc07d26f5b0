"""One pipeline in every harness.

The rules: the real executor and the virtual-time path, fed the same event sequence
(actions, gaps between decisions, what the link and the edge do with each request, when
the link is down), make the same decisions, in the same state. The real path is
``onboard.io.executor.Executor`` with ``LocalInference`` padded to a profile, on an event
loop in virtual time, with an offload client that plays the scripted edge; the virtual
path is ``sim.virtual_offload.offload``, as the virtual-time flight and the training
environment call it. Both consult the same scripted edge in request order, so a send one
path makes and the other does not shows up at once.

The order: one scripted flight (:mod:`tests.sim.decision_order`) through the real app's
decision loop, the virtual drone and the training environment's first window must give
the same sequence of decision-step instructions, at the same times, and the app and the
virtual drone the same logged decisions: a harness that reorders an iteration (or steps
around the decision step) fails here, or in the step's own order check.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from a3d import msgs
from a3d.clock import NS_PER_S
from a3d.device_profile import EdgeProfile, OnboardProfile
from a3d.flight_log import FlightLogReader
from a3d.nav.edge_view import edge_view
from a3d.nav.engines import NavOutput
from a3d.nav.preprocess import CENTRE_SQUARE
from a3d.scheduler.actions import ACTIONS, Action
from a3d.scheduler.latency import LatencyModel
from a3d.timing import TAU_S
from onboard.core.decision_step import Decide, Instruction, RunProbes
from onboard.core.edge_fallback import EdgeFallback, FallbackConfig, OffloadStatus
from onboard.core.observations import BandwidthEstimator
from onboard.io.camera.base import CameraFrame
from onboard.io.executor import Executor
from onboard.io.local_inference import LocalInference
from sim.virtual_offload import VirtualOffload, offload
from tests.mocks.virtual_time import LoopClock, run_virtual
from tests.sim import decision_order as order

ONBOARD = OnboardProfile("test", {448: 0.6, 224: 0.25, 112: 0.1})
LATENCY = LatencyModel(ONBOARD, EdgeProfile("test", (1.0,), {r: (0.05,) for r in (448, 224, 112)}))
T0_S = 1000.0  # both paths start here (0 would read as "never sent" in the messages)
IMAGE = np.random.default_rng(0).integers(0, 255, (240, 320), dtype=np.uint8)


class FakeEngine:
    """A deterministic stand-in for the model: outputs depend on the pixels it is given."""

    crop = CENTRE_SQUARE

    def served_px(self, requested_px: int) -> int:
        return requested_px  # the project's three resolutions, each as asked

    def infer(self, image: np.ndarray, resolution_px: int) -> NavOutput:
        m = float(np.mean(image, dtype=np.float64))
        return NavOutput(math.sin(m + resolution_px), (m % 1.0))

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class EdgeAnswer:
    round_trip_s: float  # upload + round trip + edge compute
    edge_s: float  # of which the edge's queue, decode and inference
    served: bool  # False: the edge answers an error (no cores for this drone)


@dataclass
class Script:
    answers: list[EdgeAnswer]
    down: tuple[float, float]  # the link is down in [down[0], down[1]) seconds
    used: int = 0

    def connected_ns(self, t_ns: int) -> bool:
        # In whole nanoseconds, as the executor's clock reads time: the real path's
        # float loop time and the virtual path's float sum may straddle a bound by less
        # than that (hypothesis found a gap equal to the outage's length).
        lo, hi = (round(b * NS_PER_S) for b in self.down)
        return not (lo <= t_ns < hi)

    def next(self) -> EdgeAnswer:
        a = self.answers[self.used % len(self.answers)]
        self.used += 1
        return a


class ScriptedEdge:
    """The virtual path's edge model."""

    def __init__(self, script: Script) -> None:
        self.script = script

    def connected(self, t_s: float) -> bool:
        return self.script.connected_ns(round(t_s * NS_PER_S))

    def round_trip(self, t_s: float, nbytes: int, resolution_px: int) -> tuple[float, float, bool]:
        a = self.script.next()
        return a.round_trip_s, a.edge_s, a.served


@dataclass(frozen=True)
class Outcome:
    location: int
    fallback: int
    ready_s: float
    sent: bool
    steering_rad: float


def real_path(events: list[tuple[int, float]], script: Script) -> tuple[list[Outcome], object]:
    async def main() -> tuple[list[Outcome], object]:
        clock = LoopClock(asyncio.get_running_loop())
        local = LocalInference(FakeEngine(), ONBOARD)  # type: ignore[arg-type]
        client = order.EdgeClient(ScriptedEdge(script), clock, FakeEngine())
        ex = Executor(local, client, clock, FallbackConfig())  # type: ignore[arg-type]
        out = []
        t0 = clock.now_ns()
        for i, (a, gap) in enumerate(events):
            await asyncio.sleep(gap)
            frame = CameraFrame(IMAGE, clock.now_ns(), i + 1, "test")
            d = await ex.decide(frame, ACTIONS[a])
            out.append(
                Outcome(
                    d.location,
                    d.fallback,
                    (d.ready_time_ns - t0) / NS_PER_S,
                    d.sent_time_ns > 0,
                    d.steering_rad,
                )
            )
        local.close()
        return out, (ex.fallback.failures, ex.fallback.skip_until_ns - t0, ex.bandwidth)

    return run_virtual(main(), start_s=T0_S)


def virtual_path(events: list[tuple[int, float]], script: Script) -> tuple[list[Outcome], object]:
    fb = EdgeFallback(FallbackConfig(), LATENCY.local_s)
    bw = BandwidthEstimator()
    edge = ScriptedEdge(script)
    engine = FakeEngine()
    t = T0_S
    out = []
    for a, gap in events:
        t += gap
        act: Action = ACTIONS[a]
        local = LATENCY.local_s(act.resolution_px)
        on_edge, sent, fallback, ready = False, False, msgs.NavDecision.FALLBACK_NONE, t + local
        if act.offload:
            view = edge_view(IMAGE, act.resolution_px, act.jpeg_quality)
            r: VirtualOffload = offload(t, view.jpeg_bytes, act.resolution_px, local, fb, bw, edge)
            on_edge, sent, fallback, ready = r.on_edge, r.status is not None, r.fallback, r.ready_s
            if r.status is OffloadStatus.EXPIRED:
                sent = False
        image = view.image if on_edge else IMAGE
        o = engine.infer(image, act.resolution_px)
        loc = msgs.Location.LOCATION_EDGE if on_edge else msgs.Location.LOCATION_ONBOARD
        out.append(Outcome(loc, fallback, ready - T0_S, sent, o.steering_rad))
        t = ready
    return out, (fb.failures, fb.skip_until_ns - round(T0_S * NS_PER_S), bw)


answers = st.builds(
    EdgeAnswer,
    st.floats(0.02, 1.5),
    st.floats(0.0, 0.01),
    st.sampled_from([True, True, True, False]),
)


@settings(max_examples=40, deadline=None)
@example(  # the link comes back the instant the first request goes (a CI failure)
    events=[(1, 0.14838551000089464)],
    edge_answers=[EdgeAnswer(1.0, 0.0, True)],
    down=(1000.0, 1000.1483855100009),
)
@given(
    events=st.lists(
        st.tuples(st.integers(0, len(ACTIONS) - 1), st.floats(0.0, 0.5)),
        min_size=1,
        max_size=25,
    ),
    edge_answers=st.lists(answers, min_size=1, max_size=10),
    down=st.tuples(st.floats(0.0, 10.0), st.floats(0.0, 3.0)).map(
        lambda p: (T0_S + p[0], T0_S + p[0] + p[1])
    ),
)
def test_real_executor_and_virtual_path_decide_alike(
    events: list[tuple[int, float]], edge_answers: list[EdgeAnswer], down: tuple[float, float]
) -> None:
    real, (r_fail, r_skip, r_bw) = real_path(events, Script(edge_answers, down))
    virt, (v_fail, v_skip, v_bw) = virtual_path(events, Script(edge_answers, down))
    assert len(real) == len(virt)
    for i, (a, b) in enumerate(zip(real, virt, strict=True)):
        assert (a.location, a.fallback, a.sent) == (b.location, b.fallback, b.sent), i
        assert math.isclose(a.ready_s, b.ready_s, abs_tol=1e-6), (i, a.ready_s, b.ready_s)
        assert a.steering_rad == b.steering_rad, i
    assert r_fail == v_fail
    assert isinstance(r_bw, BandwidthEstimator) and isinstance(v_bw, BandwidthEstimator)
    assert r_bw.samples == v_bw.samples
    if r_bw.samples:
        assert math.isclose(r_bw.estimate_mbit_s, v_bw.estimate_mbit_s, rel_tol=1e-6)
    if r_skip > -(2**60):
        assert abs(r_skip - v_skip) <= 1_000


def test_every_fallback_rule_is_exercised_alike() -> None:
    """A fixed sequence that meets each rule: answer, error reply, two timeouts and the
    back-off, a dead link, and an expiry once a slow link has been measured."""
    edge_448 = Action(448, True, 95).index
    events = [(edge_448, 0.0)] * 12 + [(edge_448, 2.5)] + [(edge_448, 0.0)] * 6
    answers = [
        EdgeAnswer(0.2, 0.05, True),  # answered
        EdgeAnswer(0.2, 0.0, False),  # an error reply: on board after it
        EdgeAnswer(1.0, 0.0, True),  # late: timeout at 0.6 s
        EdgeAnswer(1.0, 0.0, True),  # late again: back-off for 2 s
        EdgeAnswer(0.59, 0.0, True),  # just in time: a slow sample of the link
    ]
    down = (T0_S + 9.0, T0_S + 10.0)
    real, _ = real_path(events, Script(answers, down))
    virt, _ = virtual_path(events, Script(answers, down))
    assert real == [
        Outcome(o.location, o.fallback, pytest.approx(o.ready_s, abs=1e-6), o.sent, o.steering_rad)
        for o in virt
    ]
    FB = msgs.NavDecision
    kinds = {(o.fallback, o.sent) for o in real}
    assert (FB.FALLBACK_NONE, True) in kinds  # on the edge
    assert (FB.FALLBACK_EDGE_ERROR, True) in kinds
    assert (FB.FALLBACK_EDGE_LATE, True) in kinds
    assert (FB.FALLBACK_EDGE_ABSENT, False) in kinds  # backing off, link down or expired


# -- the order of an iteration: one scripted flight through every harness ----------------

TIME_TOL_NS = 1_000  # the harnesses' clocks round differently at the nanosecond


def _assert_same_sequence(got: list[tuple[object, ...]], want: list[tuple[object, ...]]) -> None:
    """The same instructions with the same arguments, at the same times (to TIME_TOL_NS)."""
    for i, (a, b) in enumerate(zip(got, want, strict=False)):
        same = a[0] == b[0] and a[2:] == b[2:] and abs(int(a[1]) - int(b[1])) <= TIME_TOL_NS  # type: ignore[call-overload]
        assert same, f"instruction {i} differs: {a} != {b}; before: {got[max(0, i - 4) : i]}"
    assert len(got) == len(want), (len(got), len(want), got[len(want) :][:4], want[len(got) :][:4])


@pytest.fixture(scope="module")
def order_runs(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[order.VirtualRun, order.AppRun, list[Instruction]]:
    virtual = order.virtual_flight(tmp_path_factory.mktemp("order"))
    return virtual, order.app_flight(virtual), order.env_first_window(virtual.edge_cores)


def test_the_app_and_the_virtual_drone_run_one_iteration_order(
    order_runs: tuple[order.VirtualRun, order.AppRun, list[Instruction]],
) -> None:
    virtual, app, _ = order_runs
    virt = order.normal(virtual.transcript, virtual.start_ns)
    real = order.normal(app.transcript, app.start_ns)
    _assert_same_sequence(real, virt)
    # The script met every branch of the step: it would not test the order otherwise.
    kinds = [x[0] for x in virt]
    probes = [x[3] for x in virt if x[0] == "RunProbes"]
    assert any(p.complexity for p in probes) and any(p.bandwidth for p in probes)
    assert kinds.count("StepScheduler") == len(order.WINDOWS)
    waits = [
        (w[1], d[1]) for w, d in itertools.pairwise(virt) if (w[0], d[0]) == ("WaitFrame", "Decide")
    ]
    assert any(t_decide > t_wait for t_wait, t_decide in waits)  # waited for a frame
    timeouts = [
        i for i, x in enumerate(virt) if x[0] == "NextIteration" and virt[i - 1][0] == "WaitFrame"
    ]
    assert len(timeouts) == 2 and virt[timeouts[-1] + 1][0] == "StepScheduler"
    assert virt[-1][0] == "EndFlight" and virt[-1][2] == "camera"
    assert all(x[3] == order.CAMERA_TIMEOUT_S for x in virt if x[0] == "WaitFrame")
    # What the harnesses did on those instructions: the same decisions logged, applied
    # by the keeper at the same times; the same scheduler steps.
    log = FlightLogReader(str(virtual.log_path))
    for topic, record in (("/nav/decision", _decision), ("/scheduler/action", _action)):
        want = [record(r.msg, virtual.start_ns) for r in log.messages(topic)]
        got = [record(m, app.start_ns) for t, m in app.log if t == topic]
        assert len(got) == len(want) > 0, topic
        for a, b in zip(got, want, strict=True):
            assert a[0] == b[0] and _close(a[1], b[1]), (topic, a, b)


def _close(a: tuple[int, ...], b: tuple[int, ...]) -> bool:
    return all(abs(x - y) <= TIME_TOL_NS for x, y in zip(a, b, strict=True))


def _rel(t_ns: int, start_ns: int) -> int:
    return t_ns - start_ns if t_ns else 0


def _decision(m: object, start_ns: int) -> tuple[tuple[object, ...], tuple[int, ...]]:
    """A logged decision: (what it is, its times after the start)."""
    assert isinstance(m, msgs.NavDecision)
    what = (m.frame_sequence, m.location, m.fallback, m.action.resolution_px, m.action.jpeg_quality)
    times = (m.capture_time_ns, m.sent_time_ns, m.ready_time_ns, m.applied_time_ns)
    return what, tuple(_rel(t, start_ns) for t in times)


def _action(m: object, start_ns: int) -> tuple[tuple[object, ...], tuple[int, ...]]:
    assert isinstance(m, msgs.SchedulerAction)
    return (m.resolution_px, m.location, m.jpeg_quality), (_rel(m.timestamp_ns, start_ns),)


def test_the_environment_runs_its_window_in_the_same_order(
    order_runs: tuple[order.VirtualRun, order.AppRun, list[Instruction]],
) -> None:
    """Where its simplifications allow: the first window (its windows are self-contained;
    a decision still in flight at the window's end is dropped, so up to the window's end;
    it has no camera timeout)."""
    virtual, _, env = order_runs
    window_ns = round(TAU_S * NS_PER_S)

    def first_window(transcript: list[Instruction], start_ns: int) -> list[tuple[object, ...]]:
        first = next(i.sequence for i in transcript if isinstance(i, Decide | RunProbes))
        return [
            x[:3] if x[0] == "WaitFrame" else x  # the env has no camera timeout
            for x in order.normal(transcript, start_ns, first_sequence=first)
            if int(x[1]) < window_ns  # type: ignore[call-overload]
        ]

    got, want = first_window(env, 0), first_window(virtual.transcript, virtual.start_ns)
    _assert_same_sequence(got, want)
    assert [x[0] for x in got].count("Submit") > 20  # it decided the whole window
