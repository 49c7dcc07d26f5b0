"""The decision step: the one order of an iteration, and its refusal of any other."""

from __future__ import annotations

import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.scheduler.actions import ACTIONS, Action
from onboard.core.camera_faults import CAMERA_FAULTS_TO_END
from onboard.core.decision_step import (
    Decide,
    DecisionStep,
    EndFlight,
    Instruction,
    NextIteration,
    RunProbes,
    StepConfig,
    StepOrderError,
    StepScheduler,
    Submit,
    WaitFrame,
)

TAU_NS = 5_000_000_000
ONBOARD, OFFLOAD = Action(448, False), Action(112, True, 60)


def step(
    *, observes_complexity: bool = True, transcript: list[Instruction] | None = None
) -> DecisionStep:
    cfg = StepConfig(
        camera_timeout_s=2.0, observes_complexity=observes_complexity, has_edge=True, tau_ns=TAU_NS
    )
    return DecisionStep(cfg, transcript)


def test_one_iteration_in_order() -> None:
    s = step()
    assert s.loop(0, commanding=True, release_reason="", scheduler_due=True) == StepScheduler(0)
    assert s.stepped(0, OFFLOAD) == WaitFrame(0, -1, 2.0)
    probes = s.frame(10, 1, last_offload_ns=0)
    assert isinstance(probes, RunProbes) and probes.plan.complexity and not probes.plan.bandwidth
    assert s.probes_started(10) == Decide(10, 1, OFFLOAD)
    assert s.ready(200) == Submit(200, 1)
    assert s.submitted(200) == NextIteration(200)
    # the next iteration: no step due, no probe (once a window), the next frame
    assert s.loop(200, commanding=True, release_reason="", scheduler_due=False) == WaitFrame(
        200, 1, 2.0
    )
    assert s.frame(210, 3, last_offload_ns=200) == Decide(210, 3, OFFLOAD)


@pytest.mark.parametrize(
    "report",
    [
        lambda s: s.frame(0, 1, last_offload_ns=0),  # a frame before the scheduler stepped
        lambda s: s.ready(0),  # a decision nobody asked for
        lambda s: s.probes_started(0),
        lambda s: s.submitted(0),
        lambda s: s.camera_timeout(0, "no frame"),
        lambda s: s.loop(0, commanding=True, release_reason="", scheduler_due=False),  # twice
    ],
)
def test_a_report_out_of_order_is_refused(report: object) -> None:
    s = step()
    s.loop(0, commanding=True, release_reason="", scheduler_due=True)
    with pytest.raises(StepOrderError):
        report(s)  # type: ignore[operator]


def test_probes_after_the_decision_are_refused() -> None:
    s = step()
    s.loop(0, commanding=True, release_reason="", scheduler_due=True)
    s.stepped(0, OFFLOAD)
    assert isinstance(s.frame(0, 1, last_offload_ns=0), RunProbes)
    with pytest.raises(StepOrderError, match="starting the probes"):
        s.ready(100)  # the harness decided without starting the probes first


def test_an_old_frame_is_refused() -> None:
    s = step()
    s.loop(0, commanding=True, release_reason="", scheduler_due=True)
    s.stepped(0, ONBOARD)
    s.frame(0, 5, last_offload_ns=0)
    s.ready(1)
    s.submitted(1)
    s.loop(1, commanding=True, release_reason="", scheduler_due=False)
    with pytest.raises(StepOrderError, match="not newer"):
        s.frame(2, 5, last_offload_ns=0)


def test_a_released_vehicle_ends_the_flight() -> None:
    s = step()
    out = s.loop(0, commanding=False, release_reason="pilot took over", scheduler_due=True)
    assert out == EndFlight(0, "released: pilot took over") and s.ended
    assert step().loop(0, commanding=False, release_reason="", scheduler_due=True) == EndFlight(
        0, "released: flight mode left OFFBOARD"
    )


# One iteration in the step's vocabulary: S? W (N | E | P? D U N).
_ITERATION = re.compile(r"(S?W(N|E|P?DUN))*(S?W?E)?")
_LETTER = {
    StepScheduler: "S",
    WaitFrame: "W",
    RunProbes: "P",
    Decide: "D",
    Submit: "U",
    NextIteration: "N",
    EndFlight: "E",
}


@settings(max_examples=200, deadline=None)
@given(
    events=st.lists(
        st.tuples(
            st.booleans(),  # the scheduler is due
            st.sampled_from(["frame", "frame", "frame", "timeout"]),
            st.integers(0, len(ACTIONS) - 1),  # the action a step chooses
            st.booleans(),  # still commanding
        ),
        max_size=60,
    ),
    observes=st.booleans(),
)
def test_any_flight_follows_the_grammar(
    events: list[tuple[bool, str, int, bool]], observes: bool
) -> None:
    """A harness that does what it is told meets every rule: the iteration's grammar,
    probes only on a step's first frame (each step at most once), the third timeout in a
    row ends the flight, a release ends it at the next iteration."""
    transcript: list[Instruction] = []
    s = step(observes_complexity=observes, transcript=transcript)
    t, seq, timeouts, probed_this_step = 0, 0, 0, False
    for due, camera, a, commanding in events:
        t += 1
        ins = s.loop(t, commanding=commanding, release_reason="x", scheduler_due=due)
        if isinstance(ins, EndFlight):
            assert not commanding
            break
        if isinstance(ins, StepScheduler):
            ins = s.stepped(t, ACTIONS[a])
            probed_this_step = False
        assert ins.after_sequence == (seq if seq else -1)
        if camera == "timeout":
            timeouts += 1
            out = s.camera_timeout(t, "no frame")
            assert isinstance(out, EndFlight) == (timeouts == CAMERA_FAULTS_TO_END)
            if isinstance(out, EndFlight):
                break
            continue
        timeouts = 0
        seq += 2
        got = s.frame(t, seq, last_offload_ns=-(2**62))
        if isinstance(got, RunProbes):
            assert not probed_this_step
            probed_this_step = True
            got = s.probes_started(t)
        assert got.action == s.action and got.sequence == seq
        s.ready(t)
        s.submitted(t)
    word = "".join(_LETTER[type(i)] for i in transcript)
    assert _ITERATION.fullmatch(word), word
