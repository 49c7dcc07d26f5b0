"""What the scheduler observes every tau, and its encoding as a policy's input vector.

The state with EIE is <c, d, b, s> (paper Sec. V-B): environment complexity (Eq. 3),
dynamics (Eq. 4), drone-edge bandwidth and the edge cores allocated to this drone. The
ablation without EIE is <theta, p, b, s>: the latest steering and collision outputs.

Since encoder v3 both carry what the drone remembers of the windows before
(:class:`onboard.scheduler_runtime.WindowMemory` keeps it, on board and in training):
its bandwidth estimate at the previous :data:`HISTORY_DEPTH` window boundaries, how old
the estimate's newest sample is, and the last window's outcome: its action (location,
resolution, quality), how many decisions it delivered and how many transfers came back.
A single past-window bandwidth cannot tell a link that is falling from one that is
recovering, nor a fresh estimate from one left over from a probe.

Encodings scale every feature to order one with fixed constants (no running
statistics), so the training environment and the drone compute the very same vector.
Unknown values (NaN: no window measured yet, no transfer yet) get safe defaults: zero
complexity and dynamics, the lowest bandwidth (so a fresh drone computes locally), zero
edge cores, a stale estimate, no previous window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError
from a3d.msgs.scheduler_pb2 import SchedulerState
from a3d.scheduler.actions import ACTIONS, N_ACTIONS, RESOLUTIONS_PX

Encoding = Literal["eie", "raw"]
ENCODINGS: tuple[Encoding, ...] = ("eie", "raw")
# Bump when the features or their scaling change: policies record the version they expect.
ENCODER_VERSION = 3
HISTORY_DEPTH = 2  # past window boundaries of the bandwidth estimate in the state
# f0, f1 (c, d or theta, p), b, the history, s, age, last action (3), decisions, transfers
OBS_DIM = 4 + HISTORY_DEPTH + 6

COMPLEXITY_SCALE = 0.2  # rad: c of a frame where 112 px is far off 448 px
DYNAMICS_SCALE = 0.2  # rad
STEERING_SCALE = 0.5  # rad
BANDWIDTH_REF_MBIT_S = 1.0
BANDWIDTH_LOG_SCALE = 2.0  # ln units: 1 unit is a factor e^2 ~ 7.4 in bandwidth
BANDWIDTH_FLOOR_MBIT_S = 0.01
# ln(1 + s) / ln(1 + 8): resolution where it matters, between no edge and a few cores
CORES_REF = 8.0
CLIP = 5.0
LINK_AGE_REF_S = 5.0  # one tau
LINK_AGE_MAX_S = 15.0  # the estimator's max_age_s: older is unknown
COUNT_REF = 64.0  # decisions or transfers in a window: ln(1 + n) / ln(1 + 64)


@dataclass(frozen=True)
class SchedulerObservation:
    """Everything any shipped policy may look at. NaN means not measured yet."""

    complexity: float = math.nan
    dynamics: float = math.nan
    bandwidth_mbit_s: float = math.nan
    edge_cores: float = 0.0
    steering_rad: float = math.nan
    collision_prob: float = math.nan
    # What the drone remembers of the windows before (encoder v3): the estimate at the
    # previous window boundaries (newest first), the age of its newest sample, and the
    # last window's action index, decisions and returned transfers (-1: no such window).
    bandwidth_history_mbit_s: tuple[float, ...] = ()
    link_age_s: float = math.nan
    last_action: int = -1
    last_decisions: int = -1
    last_transfers: int = -1

    def to_proto(self, timestamp_ns: int = 0) -> SchedulerState:
        return SchedulerState(
            timestamp_ns=timestamp_ns,
            complexity=self.complexity,
            dynamics=self.dynamics,
            bandwidth_mbit_s=self.bandwidth_mbit_s,
            edge_cores=self.edge_cores,
            steering_rad=self.steering_rad,
            collision_prob=self.collision_prob,
            bandwidth_history_mbit_s=self.bandwidth_history_mbit_s,
            link_age_s=self.link_age_s,
            last_action=self.last_action,
            last_decisions=self.last_decisions,
            last_transfers=self.last_transfers,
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
            bandwidth_history_mbit_s=tuple(msg.bandwidth_history_mbit_s),
            link_age_s=msg.link_age_s,
            last_action=msg.last_action,
            last_decisions=msg.last_decisions,
            last_transfers=msg.last_transfers,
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


def link_age_feature(link_age_s: float) -> float:
    """The age of the estimate's newest sample in tau units; unknown = as old as stale."""
    age = LINK_AGE_MAX_S if math.isnan(link_age_s) else min(max(link_age_s, 0.0), LINK_AGE_MAX_S)
    return age / LINK_AGE_REF_S


def count_feature(n: int) -> float:
    return math.log1p(n) / math.log1p(COUNT_REF) if n > 0 else 0.0


# Per action index: (offloaded, resolution / 448, JPEG quality / 100), and none
_ACTION_FEATURES: tuple[tuple[float, float, float], ...] = tuple(
    (float(a.offload), a.resolution_px / RESOLUTIONS_PX[0], a.jpeg_quality / 100.0) for a in ACTIONS
)
_NO_ACTION = (0.0, 0.0, 0.0)


def encode(obs: SchedulerObservation, encoding: Encoding) -> npt.NDArray[np.float32]:
    """The policy input, float32: <c, d> (``eie``) or <theta, p> (``raw``), then b, its
    history, s, the estimate's age, the last window's action, decisions and transfers."""
    if encoding == "eie":
        f0 = _clip(max(_or(obs.complexity, 0.0), 0.0) / COMPLEXITY_SCALE)
        f1 = _clip(max(_or(obs.dynamics, 0.0), 0.0) / DYNAMICS_SCALE)
    elif encoding == "raw":
        f0 = _clip(_or(obs.steering_rad, 0.0) / STEERING_SCALE)
        f1 = _clip(_or(obs.collision_prob, 0.0))
    else:
        raise InputError(f"unknown observation encoding {encoding!r}; use one of {ENCODINGS}")
    hist = obs.bandwidth_history_mbit_s
    past = [bandwidth_feature(hist[i] if i < len(hist) else math.nan) for i in range(HISTORY_DEPTH)]
    a = obs.last_action
    last = _ACTION_FEATURES[a] if 0 <= a < N_ACTIONS else _NO_ACTION
    return np.array(
        (
            f0,
            f1,
            bandwidth_feature(obs.bandwidth_mbit_s),
            *past,
            cores_feature(obs.edge_cores),
            link_age_feature(obs.link_age_s),
            *last,
            count_feature(obs.last_decisions),
            count_feature(obs.last_transfers),
        ),
        dtype=np.float32,
    )


def observation_bounds() -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Lower and upper bounds of every encoded feature (for a Gymnasium Box)."""
    lo = np.full(OBS_DIM, -CLIP, dtype=np.float32)
    hi = np.full(OBS_DIM, CLIP, dtype=np.float32)
    lo[3 + HISTORY_DEPTH :] = 0.0  # s, age, last action, counts are >= 0
    return lo, hi
