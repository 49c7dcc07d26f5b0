"""The scheduler on board: every tau it turns what the profiler measured into the state
<c, d, b, s> and asks its policy for the action of the next window. Pure: the app tells
it the time and feeds it decisions, probes, transfers and allocation pushes; the same
object runs in the real-time app and in the virtual-time flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from a3d import msgs
from a3d.scheduler.actions import Action
from a3d.scheduler.observation import SchedulerObservation
from a3d.scheduler.policies import Policy
from a3d.timing import TAU_S
from onboard.profiler import BandwidthEstimator, DecisionWindow

NS = 1_000_000_000


@dataclass(frozen=True)
class SchedulerStep:
    state: msgs.SchedulerState
    action: Action
    action_msg: msgs.SchedulerAction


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
        self.tau_ns = round(tau_s * NS)
        self.bandwidth = bandwidth or BandwidthEstimator()
        self.window = DecisionWindow()
        self.complexity = math.nan
        self.edge_cores = 0.0
        self.last_steering_rad = math.nan
        self.last_collision_prob = math.nan
        self.dynamics = math.nan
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
        return SchedulerObservation(
            complexity=self.complexity,
            dynamics=self.dynamics,
            bandwidth_mbit_s=self.bandwidth.value(now_ns),
            edge_cores=self.edge_cores,
            steering_rad=self.last_steering_rad,
            collision_prob=self.last_collision_prob,
        )

    def step(self, now_ns: int) -> SchedulerStep:
        """Close the window, observe, and choose the next action (call when ``due``)."""
        if self._next_ns is not None:
            # d describes the window that just ended; keep the last one if it was empty.
            d = self.window.close()
            if math.isfinite(d):
                self.dynamics = d
        obs = self.observation(now_ns)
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
