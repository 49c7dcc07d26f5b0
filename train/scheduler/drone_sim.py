"""One drone's decision loop, simulated frame by frame over a prediction table. Pure.

The rules are the drone's own: each offload is decided by
:func:`sim.virtual_offload.offload` with the onboard executor's
:class:`~onboard.core.edge_fallback.EdgeFallback` (deadline, expiry at the current bandwidth
estimate, back-off after failures) and the drone's
:class:`~onboard.core.observations.BandwidthEstimator`; each window's first iteration goes
through the drone's :class:`~onboard.core.decision_step.DecisionStep` (the scheduler's
step, the first frame, the window's probe plan), and the window's further iterations are
the step's steady ones (a frame, a decision), run here in a tight loop
(``check_order`` reports each to the step as well: the tests' order check). What the
table cannot be is a camera and a model: those are the recorded frames and the model's
predictions on them.

Within each scheduler step (a window of tau = 5 s) the navigation pipeline runs back to
back, as on board:

* when the pipeline is free at time t it takes the newest camera frame (captured at
  ``floor(t * fps) / fps``; if that frame was already used it waits for the next one);
* onboard: the decision is ready after the onboard profile's latency at the resolution;
  offload: see :mod:`sim.virtual_offload` (upload through the trace, round trip, edge
  inference at the allocated cores; late, refused, expired or backing off: on board);
* the window's probes: with ``probe_complexity`` (the policy observes EIE's c), a window
  that offloads runs the complexity probe on its first frame while the onboard computer
  waits for the edge (a window computed on board has no idle time: it keeps the last c);
  its c is the one the next state holds (on board the probe runs after the step, so a
  state's c is at least one window old); while on board with no transfer for tau, one
  448 px / JPEG 95 background offload refreshes the bandwidth estimate;
* the decision is applied when it is ready; its error is its steering minus the ground
  truth (448 px / JPEG 95, zero latency) at the frame nearest to the apply time, and the
  next decision starts then.

The step's reward is the QoN (Eq. 2) of the decisions applied inside the window. A step
is self-contained in its decisions: its action takes effect at the window's start with
a fresh decision and a fresh :class:`EdgeFallback` (the back-off does not carry over),
and a decision still in flight when the window ends is dropped. What carries over is
what the drone knows: the bandwidth estimate (fed by the window's transfers, as the
drone's own), the scheduler's memory of the windows before (the onboard runtime's own
:class:`~onboard.core.scheduler_runtime.WindowMemory`), the last decision, the dynamics, and
when it last offloaded. So the best action per step in hindsight (the oracle) is the
optimum given that knowledge.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from a3d.clock import NS_PER_S
from a3d.eie import dynamics
from a3d.errors import ConfigError, InputError
from a3d.qon import EPSILON_RAD, WINDOW_S, qon
from a3d.scheduler.actions import ACTIONS, LOCAL_448, N_ACTIONS, Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.observation import SchedulerObservation
from onboard.core.decision_ledger import (
    BANDWIDTH_PROBE_ACTION,
    BANDWIDTH_PROBE_DEADLINE_S,
    ProbePlan,
)
from onboard.core.decision_step import DecisionStep, Instruction, RunProbes, StepConfig
from onboard.core.edge_fallback import EdgeFallback, FallbackConfig, OffloadStatus
from onboard.core.observations import BandwidthEstimator
from onboard.core.scheduler_runtime import WindowMemory
from sim.traces.trace import BandwidthTrace
from sim.virtual_offload import TraceEdge, offload
from train.scheduler.prediction_table import TRUTH_ACTION, PredictionTable

_NO_PROBES = ProbePlan(complexity=False, bandwidth=False)


def _ns(t_s: float) -> int:
    return round(t_s * NS_PER_S) if math.isfinite(t_s) else -(2**62)


@dataclass(frozen=True)
class SimConfig:
    latency: LatencyModel
    window_s: float = WINDOW_S
    epsilon_rad: float = EPSILON_RAD
    fallback: FallbackConfig = field(default_factory=FallbackConfig)
    # The policy observes EIE's complexity, so the drone probes it every window.
    probe_complexity: bool = True

    def __post_init__(self) -> None:
        if not self.window_s > 0:
            raise ConfigError(f"window must be > 0 s, got {self.window_s}")

    @classmethod
    def default(cls) -> SimConfig:
        return cls(LatencyModel.default())


@dataclass
class WindowResult:
    """What one step of the decision loop did."""

    action: int
    edge_cores: float
    qon: float
    latencies_s: list[float] = field(default_factory=list)  # end to end: applied - captured
    errors_rad: list[float] = field(default_factory=list)  # |applied - truth at apply time|
    steering_rad: list[float] = field(default_factory=list)  # the applied decisions
    collision_prob: list[float] = field(default_factory=list)
    fallbacks: int = 0  # offload decisions that ran on board (late, refused, backed off)
    probed_complexity: bool = False  # the window's first frame had the complexity probe
    # What the drone knows after the window (committed by DroneSim.advance).
    bandwidth: BandwidthEstimator = field(default_factory=BandwidthEstimator)
    last_offload_s: float = -math.inf

    @property
    def n_decisions(self) -> int:
        return len(self.latencies_s)

    @property
    def offload(self) -> bool:
        return ACTIONS[self.action].offload

    @property
    def mean_latency_s(self) -> float:
        return float(np.mean(self.latencies_s)) if self.latencies_s else math.inf


class DroneSim:
    """A drone flying a stretch of one recorded flight under one bandwidth trace."""

    def __init__(self, table: PredictionTable, config: SimConfig) -> None:
        self.table = table
        self.config = config
        self._fps = table.fps
        self._truth = table.truth_rad
        self._local_s = [config.latency.local_s(a.resolution_px) for a in ACTIONS]
        self._local_col = [Action(a.resolution_px, False).index for a in ACTIONS]
        self._trace: BandwidthTrace | None = None
        self._f0 = 0
        self._lo = 0
        self._hi = 0
        self._trace_offset_s = 0.0
        self.t_s = 0.0
        self.last: WindowResult | None = None
        # What the drone knows of its latest decisions and of the link; an empty window
        # keeps the last values, as the onboard scheduler runtime does.
        self._dynamics = math.nan
        self._complexity = math.nan  # EIE's c from the last window's probe
        self._steering = math.nan
        self._collision = math.nan
        self._bandwidth = BandwidthEstimator()
        self._memory = WindowMemory()
        self._last_offload_s = -math.inf
        # The decision step of each window (no camera outage here: no timeout).
        self._step_config = StepConfig(
            camera_timeout_s=math.inf,
            observes_complexity=config.probe_complexity,
            has_edge=True,
            tau_ns=round(config.window_s * NS_PER_S),
        )
        # Tests: report every iteration to the decision step (it refuses a reordered one)
        # and record its instructions here.
        self.check_order = False
        self.transcript: list[Instruction] | None = None

    def reset(
        self, start_frame: int, trace: BandwidthTrace, trace_offset_s: float, warmup: bool = True
    ) -> None:
        """Start at table frame ``start_frame`` (time 0) with the trace ``trace_offset_s`` in.

        With ``warmup``, the window before time 0 is flown with 448 px onboard so that the
        first observation has dynamics (and, through its link probe, a bandwidth
        estimate), as a drone already flying would.
        """
        flight = int(np.searchsorted(self.table.flight_start, start_frame, side="right")) - 1
        if not 0 <= flight < self.table.n_flights:
            raise InputError(f"start frame {start_frame} is outside the table")
        self._lo, self._hi = self.table.flight_frames(flight)
        self._f0 = start_frame
        self._trace = trace
        w = self.config.window_s
        self._trace_offset_s = trace_offset_s % trace.period_s
        self.t_s = 0.0
        self.last = None
        self._dynamics = self._steering = self._collision = math.nan
        self._complexity = math.nan
        self._bandwidth = BandwidthEstimator()
        self._memory = WindowMemory()
        self._last_offload_s = -math.inf
        if warmup and start_frame - self._lo >= math.ceil(w * self._fps) + 1:
            self._remember(self.simulate(-w, LOCAL_448.index, 0.0), -w)

    def frames_left_s(self) -> float:
        return (self._hi - self._f0) / self._fps - self.t_s

    def observation(self, edge_cores: float) -> SchedulerObservation:
        """What the drone knows at the current step boundary (``edge_cores``: s, pushed)."""
        assert self._trace is not None, "reset() first"
        return self._memory.observe(
            self._bandwidth,
            round(self.t_s * NS_PER_S),
            complexity=self._complexity,
            dynamics=self._dynamics,
            edge_cores=edge_cores,
            steering_rad=self._steering,
            collision_prob=self._collision,
        )

    def _remember(self, r: WindowResult, t0_s: float) -> None:
        """Commit the window that started at ``t0_s`` to what the drone knows."""
        self._memory.start_window(self._bandwidth, round(t0_s * NS_PER_S))
        self._memory.end_window(r.action, r.n_decisions, r.bandwidth)
        if r.probed_complexity:
            # the window's probe ran on its first frame: c as the next state holds it
            k = self._f0 + math.floor(t0_s * self._fps + 1e-9)
            self._complexity = float(self.table.complexity[k])
        self.last = r
        self._bandwidth = r.bandwidth
        self._last_offload_s = r.last_offload_s
        if r.n_decisions:
            self._dynamics = dynamics(r.steering_rad, r.collision_prob)
            self._steering, self._collision = r.steering_rad[-1], r.collision_prob[-1]

    def step(self, action: int, edge_cores: float) -> WindowResult:
        """Fly the next window with ``action`` while the edge gives this drone ``edge_cores``."""
        return self.advance(self.simulate(self.t_s, action, edge_cores))

    def advance(self, result: WindowResult) -> WindowResult:
        """Commit a window simulated at the current time (as :meth:`best_action` returns)."""
        t0 = self.t_s
        self.t_s += self.config.window_s
        self._remember(result, t0)
        return result

    def simulate(self, t0_s: float, action: int, edge_cores: float) -> WindowResult:
        """The window starting at ``t0_s`` under ``action``, without moving the drone."""
        if not 0 <= action < N_ACTIONS:
            raise InputError(f"action index {action} is outside 0..{N_ACTIONS - 1}")
        trace = self._trace
        assert trace is not None, "reset() first"
        cfg = self.config
        fps = self._fps
        end = t0_s + cfg.window_s
        k0 = math.floor(t0_s * fps + 1e-9)
        k1 = math.ceil(end * fps) + 1
        a0, a1 = self._f0 + k0, self._f0 + k1 + 1
        if a0 < self._lo or a1 > self._hi:
            raise InputError(
                f"window [{t0_s:.2f}, {end:.2f}) s runs past the recorded flight "
                f"(frames {a0}..{a1} of {self._lo}..{self._hi})"
            )
        act = ACTIONS[action]
        res = WindowResult(action, edge_cores, 0.0)
        bw = res.bandwidth = copy.copy(self._bandwidth)
        last_off = self._last_offload_s
        edge = TraceEdge(trace, cfg.latency, self._trace_offset_s)
        edge.cores = edge_cores
        fb = EdgeFallback(cfg.fallback, cfg.latency.local_s)
        # The window's first iteration, as the decision step orders it: the scheduler's
        # step at the window's start, its first frame, the probes; then decide.
        t0_ns = round(t0_s * NS_PER_S)
        step = DecisionStep(self._step_config, self.transcript)
        step.loop(t0_ns, commanding=True, release_reason="", scheduler_due=True)
        step.stepped(t0_ns, act)
        first = step.frame(t0_ns, a0, last_offload_ns=_ns(last_off))
        plan = first.plan if isinstance(first, RunProbes) else _NO_PROBES
        res.probed_complexity = plan.complexity
        if plan.bandwidth:
            probe = BANDWIDTH_PROBE_ACTION
            nbytes = int(self.table.jpeg_bytes[a0, probe.index])
            p = offload(
                t0_s,
                nbytes,
                probe.resolution_px,
                0.0,
                fb,
                bw,
                edge,
                probe_deadline_s=BANDWIDTH_PROBE_DEADLINE_S,
            )
            if p.status is not None:
                last_off = t0_s + p.waited_s
        if isinstance(first, RunProbes):
            step.probes_started(t0_ns)
        truth = self._truth[a0:a1].tolist()
        pred = self.table.steering_rad[a0:a1, action].tolist()
        coll = self.table.collision_prob[a0:a1, action].tolist()
        local = self._local_s[action]
        if act.offload:
            lc = self._local_col[action]
            pred_fb = self.table.steering_rad[a0:a1, lc].tolist()
            coll_fb = self.table.collision_prob[a0:a1, lc].tolist()
            nbytes_k = self.table.jpeg_bytes[a0:a1, action].tolist()
            r_px = act.resolution_px
        lat, err, st, cp = res.latencies_s, res.errors_rad, res.steering_rad, res.collision_prob
        applied: list[float] = []
        truths: list[float] = []
        fallbacks = 0
        inv = 1.0 / fps
        t = t0_s
        last_k = k0 - 1
        # The iterations after the first are the step's steady ones (no scheduler step
        # inside the window, probes once a window): the frame, then the decision. The
        # loop runs them itself; ``check_order`` reports each to the step (tests).
        check = self.check_order
        t_free = t0_s
        while True:
            k = math.floor(t * fps + 1e-9)
            if k <= last_k:
                k = last_k + 1
                t = max(t, k * inv)
            i = k - k0
            if check and i:
                step.loop(_ns(t_free), commanding=True, release_reason="", scheduler_due=False)
                step.frame(_ns(t), self._f0 + k, last_offload_ns=_ns(last_off))
            if act.offload:
                r = offload(t, nbytes_k[i], r_px, local, fb, bw, edge)
                done = r.ready_s
                if r.status is not None:
                    last_off = t + r.waited_s
                fell_back = r.status is not OffloadStatus.OK
                if fell_back:
                    s, p = pred_fb[i], coll_fb[i]
                else:
                    s, p = pred[i], coll[i]
            else:
                fell_back = False
                done, s, p = t + local, pred[i], coll[i]
            if done >= end - 1e-9:  # lands on or after the boundary: dropped
                break
            if check:
                step.ready(_ns(done))
                step.submitted(_ns(done))
                t_free = done
            fallbacks += fell_back
            g = truth[math.floor(done * fps + 0.5) - k0]
            applied.append(s)
            truths.append(g)
            lat.append(done - k * inv)
            err.append(abs(s - g))
            st.append(s)
            cp.append(p)
            last_k = k
            t = done
        res.qon = qon(applied, truths, cfg.epsilon_rad)
        res.fallbacks = fallbacks
        res.last_offload_s = last_off
        return res

    def best_action(self, edge_cores: float) -> tuple[int, WindowResult]:
        """The oracle: the action with the highest QoN for the next window, in hindsight.

        Ties go to the lower mean latency, then to the lower index.
        """
        best: tuple[int, WindowResult] | None = None
        for a in range(N_ACTIONS):
            r = self.simulate(self.t_s, a, edge_cores)
            if (
                best is None
                or r.qon > best[1].qon
                or (r.qon == best[1].qon and r.mean_latency_s < best[1].mean_latency_s)
            ):
                best = (a, r)
        assert best is not None
        return best


__all__ = ["TRUTH_ACTION", "DroneSim", "SimConfig", "WindowResult"]
