"""The scheduler on board: every tau it turns what the profiler measured into the state
<c, d, b, s> (with what it remembers of the windows before, :class:`WindowMemory`) and
asks its policy for the action of the next window. Pure: the app tells it the time and
feeds it decisions, probes, transfers and allocation pushes; the same object runs in the
real-time app and in the virtual-time flight, and the numerical training environment
keeps its drone's memory with the same :class:`WindowMemory`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from a3d import msgs
from a3d.clock import NS_PER_S, ns_to_s
from a3d.scheduler.actions import Action
from a3d.scheduler.observation import HISTORY_DEPTH, SchedulerObservation
from a3d.scheduler.policies import Policy
from a3d.timing import TAU_S
from onboard.core.observations import BandwidthEstimator, DecisionWindow


@dataclass(frozen=True)
class SchedulerStep:
    state: msgs.SchedulerState
    action: Action
    action_msg: msgs.SchedulerAction


@dataclass
class WindowMemory:
    """What the scheduler carries from one window to the next, from the bandwidth
    estimator and the window's own bookkeeping only (nothing the executor does not
    already feed): the estimate at the previous window starts, the estimator's sample
    count there (so the transfers that came back since), and the last window's action
    and decision count.

    At a window boundary: :meth:`end_window` (the window that ends), then
    :meth:`observe` (the state), then :meth:`start_window` (the window that begins).
    """

    depth: int = HISTORY_DEPTH
    history_mbit_s: tuple[float, ...] = ()  # newest first
    samples_at_start: int = 0
    last_action: int = -1
    last_decisions: int = -1
    last_transfers: int = -1
    _started: bool = field(default=False, repr=False)

    def start_window(self, bandwidth: BandwidthEstimator, now_ns: int) -> None:
        self.history_mbit_s = (bandwidth.value(now_ns), *self.history_mbit_s)[: self.depth]
        self.samples_at_start = bandwidth.samples
        self._started = True

    def end_window(self, action: int, decisions: int, bandwidth: BandwidthEstimator) -> None:
        if not self._started:
            return
        self.last_action = action
        self.last_decisions = decisions
        self.last_transfers = bandwidth.samples - self.samples_at_start

    def observe(
        self,
        bandwidth: BandwidthEstimator,
        now_ns: int,
        *,
        complexity: float,
        dynamics: float,
        edge_cores: float,
        steering_rad: float,
        collision_prob: float,
    ) -> SchedulerObservation:
        """The state at ``now_ns``: the estimator's value and what is remembered."""
        b = bandwidth.value(now_ns)
        age = ns_to_s(now_ns - bandwidth.last_sample_ns) if math.isfinite(b) else math.nan
        return SchedulerObservation(
            complexity=complexity,
            dynamics=dynamics,
            bandwidth_mbit_s=b,
            edge_cores=edge_cores,
            steering_rad=steering_rad,
            collision_prob=collision_prob,
            bandwidth_history_mbit_s=self.history_mbit_s,
            link_age_s=age,
            last_action=self.last_action,
            last_decisions=self.last_decisions,
            last_transfers=self.last_transfers,
        )


class SchedulerRuntime:
    def __init__(
        self,
        policy: Policy,
        tau_s: float = TAU_S,
        bandwidth: BandwidthEstimator | None = None,
    ) -> None:
        if not tau_s > 0:
            raise ValueError(f"tau must be > 0 s, got {tau_s}")
        self.policy = policy
        self.tau_ns = round(tau_s * NS_PER_S)
        self.bandwidth = bandwidth or BandwidthEstimator()
        self.window = DecisionWindow()
        self.complexity = math.nan
        self.edge_cores = 0.0
        self.last_steering_rad = math.nan
        self.last_collision_prob = math.nan
        self.dynamics = math.nan
        self.memory = WindowMemory()
        self._next_ns: int | None = None
        self.current: SchedulerStep | None = None

    # -- inputs ------------------------------------------------------------------------
    def on_decision(self, steering_rad: float, collision_prob: float) -> None:
        self.window.add(steering_rad, collision_prob)
        if math.isfinite(steering_rad) and math.isfinite(collision_prob):
            self.last_steering_rad, self.last_collision_prob = steering_rad, collision_prob

    def on_complexity(self, c: float) -> None:
        if math.isfinite(c):
            self.complexity = c

    def on_allocation(self, cores: float) -> None:
        if math.isfinite(cores) and cores >= 0:
            self.edge_cores = cores

    # -- the tau clock -----------------------------------------------------------------
    def due(self, now_ns: int) -> bool:
        return self._next_ns is None or now_ns >= self._next_ns

    def next_step_ns(self) -> int | None:
        return self._next_ns

    def observation(self, now_ns: int) -> SchedulerObservation:
        return self.memory.observe(
            self.bandwidth,
            now_ns,
            complexity=self.complexity,
            dynamics=self.dynamics,
            edge_cores=self.edge_cores,
            steering_rad=self.last_steering_rad,
            collision_prob=self.last_collision_prob,
        )

    def step(self, now_ns: int) -> SchedulerStep:
        """Close the window, observe, and choose the next action (call when ``due``)."""
        if self._next_ns is not None and self.current is not None:
            decisions = len(self.window.steering_rad)
            # d describes the window that just ended; keep the last one if it was empty.
            d = self.window.close()
            if math.isfinite(d):
                self.dynamics = d
            self.memory.end_window(self.current.action.index, decisions, self.bandwidth)
        obs = self.observation(now_ns)
        self.memory.start_window(self.bandwidth, now_ns)
        action = self.policy.act(obs)
        step = SchedulerStep(
            obs.to_proto(now_ns), action, action.to_proto(now_ns, self.policy.name)
        )
        self.current = step
        # Absolute deadlines: a late step does not shift the later ones.
        if self._next_ns is None:
            self._next_ns = now_ns + self.tau_ns
        else:
            while self._next_ns <= now_ns:
                self._next_ns += self.tau_ns
        return step
