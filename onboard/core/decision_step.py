"""One iteration of the decision loop, in the one order every harness runs it. Pure.

    scheduler due? -> wait for a frame -> probes (once a window) -> decide -> submit

The harness tells the step the time and what happened, the step says what to do next;
the harness does it (log, wait, run a model, send, submit) and reports back. The
real-time app (``OnboardApp._decision_loop``), the virtual-time drone
(``sim.flight.virtual_drone``) and the training environment
(``train.scheduler.drone_sim``) all drive this object, so the order exists here only:

1. :meth:`DecisionStep.loop` (the loop is free): not commanding any more ->
   :class:`EndFlight`; the scheduler due -> :class:`StepScheduler` (step it, log its
   state and action, report the action with :meth:`~DecisionStep.stepped`); then
   :class:`WaitFrame`.
2. :meth:`~DecisionStep.frame` (a frame newer than the last one used) or
   :meth:`~DecisionStep.camera_timeout` (none within the timeout: a camera fault; three
   in a row :class:`EndFlight`, else :class:`NextIteration`, back to 1).
3. The first frame of a scheduler step: :class:`RunProbes` with the window's
   :func:`~onboard.core.decision_ledger.plan_probes`; once they are started,
   :meth:`~DecisionStep.probes_started`.
4. :class:`Decide` this frame with the step's action; when the executor has answered,
   :meth:`~DecisionStep.ready` -> :class:`Submit`: feed the decision to the scheduler,
   submit it to the supervisor and record it in the ledger; then
   :meth:`~DecisionStep.submitted` -> :class:`NextIteration`.

Each report is accepted only in the phase that asked for it: a harness that reorders
the iteration (decides before it has a frame, probes after deciding, waits without
stepping a due scheduler) gets a :class:`StepOrderError` instead of a quiet drift.
``transcript`` (a list, off by default) records every instruction given, so tests can
require that every harness executed the same sequence.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TypeVar

from a3d.scheduler.actions import Action
from onboard.core.camera_faults import CameraFaults
from onboard.core.decision_ledger import ProbePlan, plan_probes


@dataclass(frozen=True, slots=True)
class StepConfig:
    """What stays fixed during a flight. ``camera_timeout_s``: the harness's configured
    value (``--camera-timeout-s``, a flight spec's ``camera_timeout_s``), no default here."""

    camera_timeout_s: float
    observes_complexity: bool  # the policy's state has EIE's c: probe it (offloading)
    has_edge: bool  # an edge to send the bandwidth probe to
    tau_ns: int  # the scheduler's step: the bandwidth probe's staleness bound


@dataclass(frozen=True, slots=True)
class StepScheduler:
    """Step the scheduler at ``now_ns`` and log its state and action; report the action."""

    now_ns: int


@dataclass(frozen=True, slots=True)
class WaitFrame:
    """Wait up to ``timeout_s`` for a frame with a sequence above ``after_sequence``."""

    now_ns: int
    after_sequence: int
    timeout_s: float


@dataclass(frozen=True, slots=True)
class RunProbes:
    """Start the window's probes on this frame (they do not delay the decision)."""

    now_ns: int
    sequence: int
    plan: ProbePlan


@dataclass(frozen=True, slots=True)
class Decide:
    """Give this frame to the executor under this action."""

    now_ns: int
    sequence: int
    action: Action


@dataclass(frozen=True, slots=True)
class Submit:
    """The decision is out: to the scheduler, to the supervisor, to the ledger."""

    now_ns: int
    sequence: int


@dataclass(frozen=True, slots=True)
class NextIteration:
    """This iteration is over: call :meth:`DecisionStep.loop` when the loop is free."""

    now_ns: int


@dataclass(frozen=True, slots=True)
class EndFlight:
    """The loop ends the flight."""

    now_ns: int
    reason: str


Instruction = StepScheduler | WaitFrame | RunProbes | Decide | Submit | NextIteration | EndFlight


InstructionT = TypeVar("InstructionT", bound=Instruction)


class StepOrderError(RuntimeError):
    """A harness reported something the step did not ask for (a reordered iteration)."""


class Phase(enum.Enum):
    FREE = "free"  # between iterations
    STEPPING = "stepping the scheduler"
    WAITING = "waiting for a frame"
    PROBING = "starting the probes"
    DECIDING = "deciding"
    SUBMITTING = "submitting"
    ENDED = "ended"


class DecisionStep:
    """The decision loop's order and its own memory: the last frame used, the camera's
    faults in a row, the scheduler step's action and whether its probes ran."""

    def __init__(self, config: StepConfig, transcript: list[Instruction] | None = None) -> None:
        self.config = config
        self.transcript = transcript
        self.phase = Phase.FREE
        self.camera_faults = CameraFaults()
        self.used_sequence = -1
        self.action: Action | None = None
        self._probes_due = False
        self._sequence = -1  # the frame being decided

    @property
    def ended(self) -> bool:
        return self.phase is Phase.ENDED

    def _expect(self, phase: Phase, report: str) -> None:
        if self.phase is not phase:
            raise StepOrderError(
                f"decision step: {report} while {self.phase.value} (expected {phase.value})"
            )

    def _give(self, ins: InstructionT, phase: Phase) -> InstructionT:
        self.phase = phase
        if self.transcript is not None:
            self.transcript.append(ins)
        return ins

    def _wait(self, now_ns: int) -> WaitFrame:
        ins = WaitFrame(now_ns, self.used_sequence, self.config.camera_timeout_s)
        return self._give(ins, Phase.WAITING)

    # -- reports -----------------------------------------------------------------------
    def loop(
        self, now_ns: int, *, commanding: bool, release_reason: str, scheduler_due: bool
    ) -> EndFlight | StepScheduler | WaitFrame:
        """The loop is free at ``now_ns``: an iteration begins."""
        self._expect(Phase.FREE, "the loop is free")
        if not commanding:
            why = f"released: {release_reason or 'flight mode left OFFBOARD'}"
            return self._give(EndFlight(now_ns, why), Phase.ENDED)
        if scheduler_due or self.action is None:
            return self._give(StepScheduler(now_ns), Phase.STEPPING)
        return self._wait(now_ns)

    def stepped(self, now_ns: int, action: Action) -> WaitFrame:
        """The scheduler stepped and chose ``action`` for its window."""
        self._expect(Phase.STEPPING, "the scheduler stepped")
        self.action = action
        self._probes_due = True
        return self._wait(now_ns)

    def frame(self, now_ns: int, sequence: int, *, last_offload_ns: int) -> RunProbes | Decide:
        """A frame came (``last_offload_ns``: the executor's last transfer, for the plan)."""
        self._expect(Phase.WAITING, f"frame {sequence} came")
        if sequence <= self.used_sequence:
            raise StepOrderError(
                f"decision step: frame {sequence} is not newer than frame {self.used_sequence}"
            )
        self.camera_faults.on_frame()
        self.used_sequence = self._sequence = sequence
        assert self.action is not None
        if self._probes_due:  # the first frame of the scheduler's step
            self._probes_due = False
            cfg = self.config
            plan = plan_probes(
                self.action,
                observes_complexity=cfg.observes_complexity,
                has_edge=cfg.has_edge,
                now_ns=now_ns,
                last_offload_ns=last_offload_ns,
                tau_ns=cfg.tau_ns,
            )
            if plan.complexity or plan.bandwidth:
                return self._give(RunProbes(now_ns, sequence, plan), Phase.PROBING)
        return self._decide(now_ns)

    def _decide(self, now_ns: int) -> Decide:
        assert self.action is not None
        return self._give(Decide(now_ns, self._sequence, self.action), Phase.DECIDING)

    def probes_started(self, now_ns: int) -> Decide:
        self._expect(Phase.PROBING, "the probes started")
        return self._decide(now_ns)

    def camera_timeout(self, now_ns: int, detail: str) -> EndFlight | NextIteration:
        """No frame within the timeout (``detail``: what the camera said)."""
        self._expect(Phase.WAITING, "the camera timed out")
        if self.camera_faults.on_timeout():
            return self._give(EndFlight(now_ns, f"camera: {detail}"), Phase.ENDED)
        return self._give(NextIteration(now_ns), Phase.FREE)

    def ready(self, now_ns: int) -> Submit:
        """The executor answered: the decision is ready at ``now_ns``."""
        self._expect(Phase.DECIDING, "a decision is ready")
        return self._give(Submit(now_ns, self._sequence), Phase.SUBMITTING)

    def submitted(self, now_ns: int) -> NextIteration:
        """The decision went to the scheduler, the supervisor and the ledger."""
        self._expect(Phase.SUBMITTING, "the decision was submitted")
        return self._give(NextIteration(now_ns), Phase.FREE)
