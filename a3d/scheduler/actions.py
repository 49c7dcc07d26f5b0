"""The scheduler's action space (paper Sec. V-A): resolution x {onboard raw, edge JPEG q}.

JPEG compression exists only when offloading, so the space has 3 x (1 + 3) = 12 actions.
Their order (the index a policy outputs) is fixed: for each resolution 448, 224, 112:
onboard, edge q95, edge q60, edge q10. The zero-one encoding is the one-hot vector of
the index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError
from a3d.msgs.common_pb2 import LOCATION_EDGE, LOCATION_ONBOARD
from a3d.msgs.scheduler_pb2 import SchedulerAction

RESOLUTIONS_PX: tuple[int, ...] = (448, 224, 112)
JPEG_QUALITIES: tuple[int, ...] = (95, 60, 10)
# Per resolution: 0 = onboard (raw), then the edge JPEG qualities.
CHOICES_PER_RESOLUTION = 1 + len(JPEG_QUALITIES)


@dataclass(frozen=True)
class Action:
    """One scheduling configuration. ``jpeg_quality`` is 0 when running onboard."""

    resolution_px: int
    offload: bool
    jpeg_quality: int = 0

    def __post_init__(self) -> None:
        if self.resolution_px not in RESOLUTIONS_PX:
            raise InputError(
                f"resolution {self.resolution_px} px is not one of {list(RESOLUTIONS_PX)}"
            )
        if self.offload and self.jpeg_quality not in JPEG_QUALITIES:
            raise InputError(
                f"an offload needs a JPEG quality in {list(JPEG_QUALITIES)}, "
                f"got {self.jpeg_quality}"
            )
        if not self.offload and self.jpeg_quality != 0:
            raise InputError("onboard inference takes the raw frame: jpeg_quality must be 0")

    @property
    def index(self) -> int:
        ri = RESOLUTIONS_PX.index(self.resolution_px)
        ci = JPEG_QUALITIES.index(self.jpeg_quality) + 1 if self.offload else 0
        return ri * CHOICES_PER_RESOLUTION + ci

    @property
    def label(self) -> str:
        """Short name, e.g. ``448/onboard`` or ``224/edge-q60``."""
        where = f"edge-q{self.jpeg_quality}" if self.offload else "onboard"
        return f"{self.resolution_px}/{where}"

    def to_proto(self, timestamp_ns: int = 0, policy: str = "") -> SchedulerAction:
        return SchedulerAction(
            timestamp_ns=timestamp_ns,
            resolution_px=self.resolution_px,
            location=LOCATION_EDGE if self.offload else LOCATION_ONBOARD,
            jpeg_quality=self.jpeg_quality,
            policy=policy,
        )

    @classmethod
    def from_proto(cls, msg: SchedulerAction) -> Action:
        if msg.location not in (LOCATION_EDGE, LOCATION_ONBOARD):
            raise InputError(f"SchedulerAction has no valid location (got {msg.location})")
        offload = msg.location == LOCATION_EDGE
        return cls(int(msg.resolution_px), offload, int(msg.jpeg_quality) if offload else 0)

    @classmethod
    def parse(cls, text: str) -> Action:
        """Parse a label (``448/onboard``, ``224/edge-q60``) or an index (``0``..``11``)."""
        t = text.strip().lower()
        if t.isdigit():
            return action_from_index(int(t))
        try:
            res_s, where = t.split("/", 1)
            res = int(res_s)
            if where in ("onboard", "local"):
                return cls(res, False)
            if where.startswith("edge-q"):
                return cls(res, True, int(where.removeprefix("edge-q")))
        except ValueError:
            pass
        raise InputError(
            f"cannot parse action {text!r}: use e.g. '448/onboard', '224/edge-q60' or 0..11"
        )


ACTIONS: tuple[Action, ...] = tuple(
    Action(r, False) if c == 0 else Action(r, True, JPEG_QUALITIES[c - 1])
    for r in RESOLUTIONS_PX
    for c in range(CHOICES_PER_RESOLUTION)
)
N_ACTIONS = len(ACTIONS)

LOCAL_448 = ACTIONS[0]
OFFLOAD_448_Q95 = ACTIONS[1]


def action_from_index(index: int) -> Action:
    if not 0 <= index < N_ACTIONS:
        raise InputError(f"action index {index} is outside 0..{N_ACTIONS - 1}")
    return ACTIONS[index]


def one_hot(index: int) -> npt.NDArray[np.float32]:
    """The zero-one encoding of an action (paper Sec. V-A)."""
    action_from_index(index)
    v = np.zeros(N_ACTIONS, dtype=np.float32)
    v[index] = 1.0
    return v
