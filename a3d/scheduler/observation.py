"""What the scheduler observes every tau, and its encoding as a policy's input vector.

The state with EIE is <c, d, b, s> (paper Sec. V-B): environment complexity (Eq. 3),
dynamics (Eq. 4), drone-edge bandwidth and the edge cores allocated to this drone. The
ablation without EIE is <theta, p, b, s>: the latest steering and collision outputs.

Since encoder v3 both carry what the drone remembers of the windows before
(:class:`onboard.core.scheduler_runtime.WindowMemory` keeps it, on board and in training):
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


# The feature functions below are on every decision's path (encode: ~10 of them): each
# is one call with its clipping and NaN defaults written inline, no helper calls.
# ``not x > floor`` is true for NaN too.


def bandwidth_feature(bandwidth_mbit_s: float) -> float:
    b = bandwidth_mbit_s if bandwidth_mbit_s > BANDWIDTH_FLOOR_MBIT_S else BANDWIDTH_FLOOR_MBIT_S
    f = math.log(b / BANDWIDTH_REF_MBIT_S) / BANDWIDTH_LOG_SCALE
    return -CLIP if f < -CLIP else CLIP if f > CLIP else f


_LOG1P_CORES_REF = math.log1p(CORES_REF)


def cores_feature(edge_cores: float) -> float:
    f = math.log1p(edge_cores) / _LOG1P_CORES_REF if edge_cores > 0.0 else 0.0
    return CLIP if f > CLIP else f


def link_age_feature(link_age_s: float) -> float:
    """The age of the estimate's newest sample in tau units; unknown = as old as stale."""
    age = LINK_AGE_MAX_S if math.isnan(link_age_s) else min(max(link_age_s, 0.0), LINK_AGE_MAX_S)
    return age / LINK_AGE_REF_S


_LOG1P_COUNT_REF = math.log1p(COUNT_REF)


def count_feature(n: int) -> float:
    return math.log1p(n) / _LOG1P_COUNT_REF if n > 0 else 0.0


# Per action index: (offloaded, resolution / 448, JPEG quality / 100), and none
_ACTION_FEATURES: tuple[tuple[float, float, float], ...] = tuple(
    (float(a.offload), a.resolution_px / RESOLUTIONS_PX[0], a.jpeg_quality / 100.0) for a in ACTIONS
)
_NO_ACTION = (0.0, 0.0, 0.0)

#: The name of each column of :func:`encode`'s output, in order (``eie`` names the first
#: two; under ``raw`` they hold steering and collision instead).
FEATURE_NAMES: tuple[str, ...] = (
    "complexity",
    "dynamics",
    "bandwidth",
    *(f"bandwidth_prev{i + 1}" for i in range(HISTORY_DEPTH)),
    "edge_cores",
    "link_age",
    "last_location",
    "last_resolution",
    "last_quality",
    "last_decisions",
    "last_transfers",
)


def encode(obs: SchedulerObservation, encoding: Encoding) -> npt.NDArray[np.float32]:
    """The policy input, float32: <c, d> (``eie``) or <theta, p> (``raw``), then b, its
    history, s, the estimate's age, the last window's action, decisions and transfers."""
    if encoding == "eie":
        c, d, s0, s1 = obs.complexity, obs.dynamics, COMPLEXITY_SCALE, DYNAMICS_SCALE
    elif encoding == "raw":
        c, d, s0, s1 = obs.steering_rad, obs.collision_prob, STEERING_SCALE, 1.0
    else:
        raise InputError(f"unknown observation encoding {encoding!r}; use one of {ENCODINGS}")
    if encoding == "eie":  # c and d are >= 0; NaN (not measured) is 0
        f0 = c / s0 if c > 0.0 else 0.0
        f1 = d / s1 if d > 0.0 else 0.0
    else:
        f0 = 0.0 if math.isnan(c) else c / s0
        f1 = 0.0 if math.isnan(d) else d / s1
    hist = obs.bandwidth_history_mbit_s
    n = len(hist)
    a = obs.last_action
    last = _ACTION_FEATURES[a] if 0 <= a < N_ACTIONS else _NO_ACTION
    return np.array(
        (
            -CLIP if f0 < -CLIP else CLIP if f0 > CLIP else f0,
            -CLIP if f1 < -CLIP else CLIP if f1 > CLIP else f1,
            bandwidth_feature(obs.bandwidth_mbit_s),
            *[bandwidth_feature(hist[i] if i < n else math.nan) for i in range(HISTORY_DEPTH)],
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
