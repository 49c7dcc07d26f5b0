"""Replay of the scheduler: the onboard scheduler runtime, fed the flight's recorded
inputs, must reach the recorded states and choose the recorded actions.

Inputs from the log, in time order, as the app fed them: every decision (to the window's
dynamics, when it was ready), every allocation push, every transfer's bandwidth sample
(``/link/sample`` carries the outcome and the edge time the estimator was given), and the
complexity probe, run again with the model on the first recorded frame of each window.
At each recorded ``/scheduler/state`` the runtime steps and its state and action are
compared with the recorded ones.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from a3d import msgs
from a3d.errors import ConfigError
from a3d.nav.engines import NavEngine
from a3d.scheduler.actions import Action
from a3d.scheduler.policies import Policy, make_policy, observes_complexity
from onboard.core.decision_ledger import PROBE_HIGH_PX, PROBE_LOW_PX, plan_probes
from onboard.core.edge_fallback import OffloadStatus
from onboard.core.observations import complexity_from_probe
from onboard.core.scheduler_runtime import SchedulerRuntime

STATE_TOL = 1e-6  # relative, on c, d, b and s
_STATE_FIELDS = ("complexity", "dynamics", "bandwidth_mbit_s", "edge_cores")


@dataclass
class SchedulerReplay:
    windows: int = 0
    state_max_diff: float = 0.0
    dynamics_max_diff: float = 0.0
    mismatches: list[str] = field(default_factory=list)


def policy_of(actions: list[msgs.SchedulerAction]) -> Policy:
    name = actions[0].policy
    fixed = None
    if name.startswith("fixed:"):
        name, fixed = "fixed", Action.parse(name.removeprefix("fixed:"))
    return make_policy(name, action=fixed)


def _rel(a: float, b: float) -> float:
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    return abs(a - b) / max(1.0, abs(b))


def replay_scheduler(
    states: list[msgs.SchedulerState],
    actions: list[msgs.SchedulerAction],
    decisions: list[msgs.NavDecision],
    allocations: list[msgs.EdgeAllocation],
    links: list[msgs.LinkSample],
    frame_at: Callable[[int], np.ndarray | None],
    engine: NavEngine,
) -> SchedulerReplay:
    """``frame_at(capture_time_ns)``: the recorded frame of a decision (None if missing)."""
    out = SchedulerReplay()
    if not actions or not states:
        return out
    try:
        policy = policy_of(actions)
    except ConfigError as exc:
        out.mismatches.append(f"cannot rebuild policy {actions[0].policy!r}: {exc}")
        return out
    rt = SchedulerRuntime(policy)
    probes = observes_complexity(policy)
    # (time, order, kind, payload): at one time, inputs before the step that reads them
    events: list[tuple[int, int, str, object]] = []
    for d in decisions:
        events.append((d.ready_time_ns, 0, "decision", d))
    for a in allocations:
        events.append((a.timestamp_ns, 0, "allocation", a))
    for s in links:
        if s.source == "transfer" and s.outcome:
            events.append((s.timestamp_ns, 0, "link", s))
    for k, st in enumerate(states):
        events.append((st.timestamp_ns, 1, "step", k))
    heapq.heapify(events)
    starts = sorted(d.action.timestamp_ns for d in decisions)
    by_start = {d.action.timestamp_ns: d for d in decisions}
    while events:
        t, _, kind, payload = heapq.heappop(events)
        if kind == "decision":
            assert isinstance(payload, msgs.NavDecision)
            rt.on_decision(payload.steering_rad, payload.collision_prob)
        elif kind == "allocation":
            assert isinstance(payload, msgs.EdgeAllocation)
            rt.on_allocation(payload.allocated_cores)
        elif kind == "link":
            assert isinstance(payload, msgs.LinkSample)
            rt.bandwidth.on_offload(
                OffloadStatus(payload.outcome),
                payload.bytes,
                payload.rtt_s,
                payload.edge_time_s,
                payload.timestamp_ns,
            )
        else:
            assert isinstance(payload, int)
            _step(out, rt, t, states[payload], actions[payload])
            plan = plan_probes(
                Action.from_proto(actions[payload]),
                observes_complexity=probes,
                has_edge=True,
                now_ns=t,
                last_offload_ns=t,
                tau_ns=rt.tau_ns,
            )
            if plan.complexity:  # the window's probe runs on its first decision's frame
                i = np.searchsorted(starts, t)
                first = by_start.get(starts[i]) if i < len(starts) else None
                img = frame_at(first.capture_time_ns) if first is not None else None
                if img is not None:
                    hi = engine.infer(img, engine.served_px(PROBE_HIGH_PX))
                    lo = engine.infer(img, engine.served_px(PROBE_LOW_PX))
                    rt.on_complexity(
                        complexity_from_probe(
                            (hi.steering_rad, hi.collision_prob),
                            (lo.steering_rad, lo.collision_prob),
                        )
                    )
    return out


def _step(
    out: SchedulerReplay,
    rt: SchedulerRuntime,
    t: int,
    st: msgs.SchedulerState,
    act: msgs.SchedulerAction,
) -> None:
    out.windows += 1
    step = rt.step(t)
    again = step.state
    for f in _STATE_FIELDS:
        diff = _rel(getattr(again, f), getattr(st, f))
        out.state_max_diff = max(out.state_max_diff, diff)
        if f == "dynamics" and math.isfinite(diff):
            out.dynamics_max_diff = max(out.dynamics_max_diff, abs(again.dynamics - st.dynamics))
        if diff > STATE_TOL:
            out.mismatches.append(
                f"window at {t / 1e9:.1f} s: {f} {getattr(st, f):.6g} -> {getattr(again, f):.6g}"
            )
    recorded = Action.from_proto(act)
    if step.action != recorded:
        out.mismatches.append(f"window at {t / 1e9:.1f} s: {recorded.label} -> {step.action.label}")
