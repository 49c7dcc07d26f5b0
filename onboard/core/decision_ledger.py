"""The decision loop's bookkeeping, pure: which decisions are waiting for their first
setpoint, and what the loop probes once per scheduler window.

The real-time app (``onboard/io/app.py``) and the virtual-time flight drive the same ledger:

* a decision is *ready* when the executor returns it; the flight controller takes it at
  once (or refuses it: then it is logged at once, never applied);
* it is *applied* when the first setpoint that flies on it goes out; it is logged then,
  with ``applied_time_ns`` set, so the log holds each decision's whole timing trail
  (end-to-end latency = applied - capture). Older decisions still waiting at that moment
  were superseded before any setpoint flew on them: logged unapplied;
* once per scheduler window (the first frame of a scheduler step,
  :mod:`onboard.core.decision_step`) the loop probes (:func:`plan_probes`): the complexity c of
  EIE (one frame at 448 and at 112 px on board) when the policy observes it and the
  window offloads, so that the onboard computer idles (c is measured "at idle times":
  a window computed on board has none, and keeps the last c); and, while the window
  computes on board, one background offload when no transfer has refreshed the
  bandwidth estimate for tau.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from a3d import msgs
from a3d.scheduler.actions import Action

_FB = msgs.NavDecision.Fallback
# The complexity probe (EIE, Eq. 3): one frame at the highest and the lowest resolution.
PROBE_HIGH_PX = 448
PROBE_LOW_PX = 112
# The bandwidth probe: one frame as the edge's ground truth would be sent, with a
# generous deadline (it measures the link; no decision waits for it).
BANDWIDTH_PROBE_ACTION = Action(448, True, 95)
BANDWIDTH_PROBE_DEADLINE_S = 5.0


@dataclass(frozen=True)
class ProbePlan:
    complexity: bool  # run the complexity probe on this frame, alongside the decision
    bandwidth: bool  # send one background offload to measure the link


def plan_probes(
    action: Action,
    *,
    observes_complexity: bool,
    has_edge: bool,
    now_ns: int,
    last_offload_ns: int,
    tau_ns: int,
) -> ProbePlan:
    """What to probe at the first frame of a window (see the module docstring).

    While offloading, the onboard computer idles waiting for the edge: the complexity
    probe runs alongside. On board it would have to run before the window's first
    decision (0.67 s of the UP Core's 5 s window), so it does not run there.
    """
    return ProbePlan(
        complexity=observes_complexity and action.offload,
        bandwidth=(not action.offload) and has_edge and now_ns - last_offload_ns > tau_ns,
    )


@dataclass
class DecisionLedger:
    pending: dict[int, msgs.NavDecision] = field(default_factory=dict)  # by capture time
    decisions: int = 0
    offloaded: int = 0
    fallbacks: int = 0
    refused: int = 0

    def on_ready(self, d: msgs.NavDecision, accepted: bool) -> list[msgs.NavDecision]:
        """A decision came out of the executor; ``accepted``: the controller took it.
        Returns what to log now (a refused decision)."""
        self.decisions += 1
        self.offloaded += d.location == msgs.Location.LOCATION_EDGE
        self.fallbacks += d.fallback != _FB.FALLBACK_NONE
        if not accepted:
            self.refused += 1
            return [d]
        self.pending[d.capture_time_ns] = d
        return []

    def on_setpoint(self, decision_capture_time_ns: int, t_ns: int) -> list[msgs.NavDecision]:
        """A setpoint flying on the decision about that capture went out at ``t_ns``.
        Returns what to log now: that decision (applied) and the ones it superseded."""
        d = self.pending.pop(decision_capture_time_ns, None)
        if d is None:
            return []
        d.applied_time_ns = t_ns
        older = sorted(k for k in self.pending if k < decision_capture_time_ns)
        return [d] + [self.pending.pop(k) for k in older]

    def drain(self) -> list[msgs.NavDecision]:
        """At the end: decisions ready but never applied."""
        out = [self.pending[k] for k in sorted(self.pending)]
        self.pending.clear()
        return out
