"""The learned scheduler's fallback: per band of edge cores, the best action on average.

A network fitted to per-window rewards also fits each training flight's reward *level*,
which does not carry over to other flights (experiments/2026-12-24-scheduler-recipe-variants.md): on
held-out flights its choice can lose to a single fixed action. So a trained policy may
carry a :class:`CoresBaseline`: for each band of allocated edge cores, the action whose
mean reward over the training labels is highest in that band, and a margin. The policy
departs from its band's action only where its network predicts a gain above the margin;
the training recipe picks the margin on the validation scenarios (``inf``: never depart,
the policy is then the best static action of each edge size, which still adapts to the
allocator re-dividing the cores in flight).

At take-off there is no previous window (its encoded resolution is 0, which no window
gives): the network never saw such a state, since the numerical environment's episodes
start after a warm-up window, so there the policy takes its band's action whatever the
network says (in flight, the first window's override picked the edge at 1 core, where
it times out).

Pure numpy, no clock: the same rule on board, in virtual time and in the training
environment.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError
from a3d.scheduler.actions import N_ACTIONS
from a3d.scheduler.observation import FEATURE_NAMES, cores_feature

#: Upper bounds (inclusive) of the bands, in allocated cores: none, then a factor 1.25
#: apart from 0.5 to 9.1 cores, then the rest (training draws up to 12 cores: a band
#: above 9.1 would hold a few hundred rows, too few to rank actions 0.2 points apart).
#: The bounds sit between the integers so that an allocation of exactly 1, 2, 4 or 8
#: cores is not on an edge where float32 rounding of the encoded feature could put it
#: in either band.
DEFAULT_CORES_UPPER: tuple[float, ...] = (
    0.0,
    *(round(0.5 * 1.25**k, 4) for k in range(14)),
    math.inf,
)
CORES_COLUMN = FEATURE_NAMES.index("edge_cores")
#: 0 in this column: no previous window (take-off), never in training.
FIRST_WINDOW_COLUMN = FEATURE_NAMES.index("last_resolution")


@dataclass(frozen=True)
class CoresBaseline:
    cores_upper: tuple[float, ...]  # ascending, inclusive upper bounds; the last is inf
    actions: tuple[int, ...]  # the band's action index
    margin: float  # reward units (QoN); inf: always the band's action
    # the bounds as encoded features (what the policy's input holds)
    feature_upper: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        up = self.cores_upper
        if not up or len(up) != len(self.actions):
            raise ConfigError(f"cores baseline: {len(up)} bands but {len(self.actions)} actions")
        if any(b <= a for a, b in itertools.pairwise(up)) or up[-1] != math.inf:
            raise ConfigError(f"cores baseline: bounds {up} must rise and end at inf")
        if any(not 0 <= a < N_ACTIONS for a in self.actions):
            raise ConfigError(f"cores baseline: actions {self.actions} outside 0..{N_ACTIONS - 1}")
        if not self.margin >= 0:  # NaN too
            raise ConfigError(f"cores baseline: margin {self.margin} must be >= 0")
        object.__setattr__(
            self, "feature_upper", tuple(float(np.float32(cores_feature(c))) for c in up)
        )

    def band_action(self, x: npt.NDArray[np.float32]) -> int:
        """The band's action for one encoded observation."""
        return self.actions[bisect.bisect_left(self.feature_upper, float(x[CORES_COLUMN]))]

    def band_actions(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        """The same for a batch of encoded observations."""
        idx = np.searchsorted(np.asarray(self.feature_upper), x[:, CORES_COLUMN], side="left")
        return np.asarray(self.actions, dtype=np.int64)[idx]

    def with_margin(self, margin: float) -> CoresBaseline:
        return CoresBaseline(self.cores_upper, self.actions, margin)


def fit_baseline(
    rewards: npt.NDArray[np.float32],
    cores: npt.NDArray[np.float32],
    margin: float,
    cores_upper: Sequence[float] = DEFAULT_CORES_UPPER,
) -> CoresBaseline:
    """Per band, the action with the highest mean reward over the rows in it
    (``rewards``: (n, 12), ``cores``: (n,) the rows' allocated cores); a band without a
    row takes the nearest lower band's action (the first non-empty one's if none)."""
    if rewards.ndim != 2 or rewards.shape[1] != N_ACTIONS or rewards.shape[0] != cores.shape[0]:
        raise ConfigError(f"fit_baseline: rewards {rewards.shape} and cores {cores.shape}")
    up = tuple(cores_upper)
    band = np.searchsorted(np.asarray(up), cores, side="left")
    best: list[int | None] = []
    for k in range(len(up)):
        rows = rewards[band == k]
        best.append(int(np.argmax(rows.mean(axis=0))) if rows.shape[0] else None)
    known = [a for a in best if a is not None]
    if not known:
        raise ConfigError("fit_baseline: no labelled rows")
    actions: list[int] = []
    last = known[0]
    for a in best:
        last = a if a is not None else last
        actions.append(last)
    return CoresBaseline(up, tuple(actions), margin)


__all__ = ["DEFAULT_CORES_UPPER", "FIRST_WINDOW_COLUMN", "CoresBaseline", "fit_baseline"]
