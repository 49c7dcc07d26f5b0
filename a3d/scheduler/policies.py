"""Scheduler policies: one interface, the paper's baselines and the trained ones.

Every tau the scheduler runtime (on board, in HIL, in the numerical environment) builds a
:class:`SchedulerObservation` and asks its policy for an :class:`Action`.

* ``local``: 448 px on board, always (the paper's Local);
* ``offload``: 448 px, JPEG 95 to the edge, always (Offload);
* ``dynamic``: 448 px, JPEG 95, at the location with the lower expected latency from the
  device profiles, the measured bandwidth and the allocated edge cores (Dynamic Offload);
* ``fixed``: any one given action;
* ``a3d``, ``a3d-noeie``, ``a3d-lat``, ``a3d-a2c`` (the paper's A2C configuration), ``dqn``:
  trained policies shipped as numpy files.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from a3d.errors import ConfigError
from a3d.scheduler.actions import LOCAL_448, OFFLOAD_448_Q95, Action
from a3d.scheduler.jpeg_sizes import JpegSizes, load_jpeg_sizes
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.mlp import SHIPPED_POLICIES, load_shipped_policy
from a3d.scheduler.observation import SchedulerObservation

BASELINE_POLICIES: tuple[str, ...] = ("local", "offload", "dynamic", "fixed")
POLICY_NAMES: tuple[str, ...] = BASELINE_POLICIES + SHIPPED_POLICIES


@runtime_checkable
class Policy(Protocol):
    """Maps what the scheduler observes to the configuration of the next tau seconds."""

    name: str

    def act(self, observation: SchedulerObservation) -> Action: ...


class FixedPolicy:
    def __init__(self, action: Action, name: str | None = None) -> None:
        self.action = action
        self.name = name or f"fixed:{action.label}"

    def act(self, observation: SchedulerObservation) -> Action:
        return self.action


class LocalPolicy(FixedPolicy):
    def __init__(self) -> None:
        super().__init__(LOCAL_448, "local")


class OffloadPolicy(FixedPolicy):
    def __init__(self) -> None:
        super().__init__(OFFLOAD_448_Q95, "offload")


class DynamicPolicy:
    """The location with the lower expected latency, at a fixed 448 px / JPEG 95."""

    name = "dynamic"

    def __init__(self, latency: LatencyModel, jpeg_bytes_448_q95: float) -> None:
        if not (jpeg_bytes_448_q95 > 0 and math.isfinite(jpeg_bytes_448_q95)):
            raise ConfigError(f"expected JPEG size must be > 0 bytes, got {jpeg_bytes_448_q95}")
        self.latency = latency
        self.jpeg_bytes = jpeg_bytes_448_q95

    def expected_latencies_s(self, observation: SchedulerObservation) -> tuple[float, float]:
        """(onboard, offload) expected latency for this observation."""
        b = observation.bandwidth_mbit_s
        s = observation.edge_cores
        local = self.latency.local_s(448)
        if math.isnan(b) or math.isnan(s):
            return local, math.inf
        return local, self.latency.offload_s(448, self.jpeg_bytes, b, s)

    def act(self, observation: SchedulerObservation) -> Action:
        local, edge = self.expected_latencies_s(observation)
        return OFFLOAD_448_Q95 if edge < local else LOCAL_448


def observes_complexity(policy: Policy) -> bool:
    """Whether the policy's state includes EIE's complexity c (so the drone must probe it:
    one frame at 448 and at 112 px each window). The baselines ignore c."""
    return getattr(policy, "encoding", None) == "eie"


def profile_mismatch(policy: Policy, onboard_profile: str) -> str:
    """A warning when a trained policy was tuned for another onboard computer ("" if not).

    The policy runs unchanged anywhere, but its choices are tuned to the latencies it was
    trained with."""
    trained = getattr(policy, "meta", {}).get("onboard_profile")
    if trained and trained != onboard_profile:
        return (
            f"policy {policy.name!r} was trained for the {trained!r} onboard profile, this "
            f"drone uses {onboard_profile!r}: retrain it with `a3d scheduler train "
            f"--onboard-profile {onboard_profile}` for choices tuned to this computer"
        )
    return ""


def make_policy(
    name: str,
    *,
    latency: LatencyModel | None = None,
    jpeg_sizes: JpegSizes | None = None,
    action: Action | None = None,
) -> Policy:
    """A policy by name (see the module docstring); ``fixed`` needs ``action``."""
    if name == "local":
        return LocalPolicy()
    if name == "offload":
        return OffloadPolicy()
    if name == "dynamic":
        sizes = jpeg_sizes if jpeg_sizes is not None else load_jpeg_sizes()
        return DynamicPolicy(latency or LatencyModel.default(), sizes[(448, 95)])
    if name == "fixed":
        if action is None:
            raise ConfigError("policy 'fixed' needs an action (e.g. --action 224/edge-q60)")
        return FixedPolicy(action)
    if name in SHIPPED_POLICIES:
        return load_shipped_policy(name)
    raise ConfigError(f"unknown scheduler policy {name!r}; known: {', '.join(POLICY_NAMES)}")
