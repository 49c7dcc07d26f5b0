"""Latency of one navigation decision, from device profiles. Pure.

* onboard: the onboard profile's latency at the resolution;
* offload: round trip + JPEG bytes / bandwidth + edge inference at the resolution and
  the allocated cores (edge profile).

Below the smallest measured core count an edge container is throttled by its CPU quota
(cgroup ``cpu.max``), so its latency grows as ``1 / cores`` from the profile's smallest
entry; above the largest it stays flat (the profile is clamped there, the paper's Fig. 12
flattens beyond 10 cores). No cores means no service.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from a3d.device_profile import (
    EdgeProfile,
    OnboardProfile,
    load_edge_profile,
    load_onboard_profile,
)
from a3d.errors import ConfigError
from a3d.scheduler.actions import Action

# The PX4 Vision kit's companion computer (the paper's prototype): the profile the shipped
# policies are trained for, and the one a HIL flight pads to.
DEFAULT_ONBOARD_PROFILE = "up_core"
DEFAULT_EDGE_PROFILE = "paper_workstation"
# Drone-edge round trip excluding the image transfer (request header + reply). An
# assumption: a 3G/HSDPA link of the traces' kind has 40-100 ms; WiFi a few ms.
DEFAULT_RTT_S = 0.05


@dataclass(frozen=True)
class LatencyModel:
    onboard: OnboardProfile
    edge: EdgeProfile
    rtt_s: float = DEFAULT_RTT_S

    def __post_init__(self) -> None:
        if not (self.rtt_s >= 0 and math.isfinite(self.rtt_s)):
            raise ConfigError(f"round trip must be a finite time >= 0, got {self.rtt_s}")

    @classmethod
    def default(cls) -> LatencyModel:
        """The paper's prototype: an UP Core on board, its workstation as the edge."""
        return cls(
            load_onboard_profile(DEFAULT_ONBOARD_PROFILE), load_edge_profile(DEFAULT_EDGE_PROFILE)
        )

    def local_s(self, resolution_px: int) -> float:
        return self.onboard.latency(resolution_px)

    def edge_compute_s(self, resolution_px: int, cores: float) -> float:
        if not cores > 0:
            return math.inf
        lowest = self.edge.cores[0]
        if cores < lowest:
            return self.edge.latency(resolution_px, lowest) * lowest / cores
        return self.edge.latency(resolution_px, cores)

    @staticmethod
    def transmit_s(nbytes: float, bandwidth_mbit_s: float) -> float:
        """Transfer time at a constant bandwidth (inf when there is none)."""
        if nbytes <= 0:
            return 0.0
        if not bandwidth_mbit_s > 0:
            return math.inf
        return nbytes * 8e-6 / bandwidth_mbit_s

    def offload_s(
        self, resolution_px: int, nbytes: float, bandwidth_mbit_s: float, cores: float
    ) -> float:
        """Expected offload latency at a constant bandwidth."""
        return (
            self.rtt_s
            + self.transmit_s(nbytes, bandwidth_mbit_s)
            + self.edge_compute_s(resolution_px, cores)
        )

    def expected_s(
        self, action: Action, nbytes: float, bandwidth_mbit_s: float, cores: float
    ) -> float:
        if action.offload:
            return self.offload_s(action.resolution_px, nbytes, bandwidth_mbit_s, cores)
        return self.local_s(action.resolution_px)
