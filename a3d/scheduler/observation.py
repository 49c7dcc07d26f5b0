"""What the scheduler observes every tau, and its encoding as a policy's input vector.

The state with EIE is <c, d, b, s> (paper Sec. V-B): environment complexity (Eq. 3),
dynamics (Eq. 4), drone-edge bandwidth and the edge cores allocated to this drone. The
ablation without EIE is <theta, p, b, s>: the latest steering and collision outputs.

Encodings scale every feature to order one with fixed constants (no running
statistics), so the training environment and the drone compute the very same vector.
Unknown values (NaN: no window measured yet, no transfer yet) get safe defaults: zero
complexity and dynamics, the lowest bandwidth (so a fresh drone computes locally), zero
edge cores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError
from a3d.msgs.scheduler_pb2 import SchedulerState

Encoding = Literal["eie", "raw"]
ENCODINGS: tuple[Encoding, ...] = ("eie", "raw")
OBS_DIM = 4
# Bump when the scaling below changes: shipped policies record the version they expect.
ENCODER_VERSION = 2

COMPLEXITY_SCALE = 0.2  # rad: c of a frame where 112 px is far off 448 px
DYNAMICS_SCALE = 0.2  # rad
STEERING_SCALE = 0.5  # rad
BANDWIDTH_REF_MBIT_S = 1.0
BANDWIDTH_LOG_SCALE = 2.0  # ln units: 1 unit is a factor e^2 ~ 7.4 in bandwidth
BANDWIDTH_FLOOR_MBIT_S = 0.01
# ln(1 + s) / ln(1 + 8): resolution where it matters, between no edge and a few cores
CORES_REF = 8.0
CLIP = 5.0


@dataclass(frozen=True)
class SchedulerObservation:
    """Everything any shipped policy may look at. NaN means not measured yet."""

    complexity: float = math.nan
    dynamics: float = math.nan
    bandwidth_mbit_s: float = math.nan
    edge_cores: float = 0.0
    steering_rad: float = math.nan
    collision_prob: float = math.nan

    def to_proto(self, timestamp_ns: int = 0) -> SchedulerState:
        return SchedulerState(
            timestamp_ns=timestamp_ns,
            complexity=self.complexity,
            dynamics=self.dynamics,
            bandwidth_mbit_s=self.bandwidth_mbit_s,
            edge_cores=self.edge_cores,
            steering_rad=self.steering_rad,
            collision_prob=self.collision_prob,
        )

    @classmethod
    def from_proto(cls, msg: SchedulerState) -> SchedulerObservation:
        return cls(
            complexity=msg.complexity,
            dynamics=msg.dynamics,
            bandwidth_mbit_s=msg.bandwidth_mbit_s,
            edge_cores=msg.edge_cores,
            steering_rad=msg.steering_rad,
            collision_prob=msg.collision_prob,
        )


def _or(value: float, default: float) -> float:
    return default if math.isnan(value) else value


def _clip(x: float) -> float:
    return -CLIP if x < -CLIP else CLIP if x > CLIP else x


def bandwidth_feature(bandwidth_mbit_s: float) -> float:
    b = max(_or(bandwidth_mbit_s, 0.0), BANDWIDTH_FLOOR_MBIT_S)
    return _clip(math.log(b / BANDWIDTH_REF_MBIT_S) / BANDWIDTH_LOG_SCALE)


def cores_feature(edge_cores: float) -> float:
    return _clip(math.log1p(max(_or(edge_cores, 0.0), 0.0)) / math.log1p(CORES_REF))


def encode(obs: SchedulerObservation, encoding: Encoding) -> npt.NDArray[np.float32]:
    """The policy input: <c, d, b, s> (``eie``) or <theta, p, b, s> (``raw``), float32."""
    b = bandwidth_feature(obs.bandwidth_mbit_s)
    s = cores_feature(obs.edge_cores)
    if encoding == "eie":
        f0 = _clip(max(_or(obs.complexity, 0.0), 0.0) / COMPLEXITY_SCALE)
        f1 = _clip(max(_or(obs.dynamics, 0.0), 0.0) / DYNAMICS_SCALE)
    elif encoding == "raw":
        f0 = _clip(_or(obs.steering_rad, 0.0) / STEERING_SCALE)
        f1 = _clip(_or(obs.collision_prob, 0.0))
    else:
        raise InputError(f"unknown observation encoding {encoding!r}; use one of {ENCODINGS}")
    return np.array((f0, f1, b, s), dtype=np.float32)


def observation_bounds() -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Lower and upper bounds of every encoded feature (for a Gymnasium Box)."""
    lo = np.array((-CLIP, -CLIP, -CLIP, 0.0), dtype=np.float32)
    hi = np.full(OBS_DIM, CLIP, dtype=np.float32)
    return lo, hi
