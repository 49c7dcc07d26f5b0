"""Training on freshly rendered frames: a fixed-size pool refreshed from a frame stream.

A fixed set of a few thousand renders is seen ten times or more in a run, and the model
learns its routes rather than roads. A :class:`FrameSource` (in this project the
simulated world's renderer, ``train.nav.recipe.RenderedFrames``) yields an endless,
seeded sequence of labelled 448 px frames instead; :class:`FramePool` keeps ``size`` of
them in memory and replaces ``refresh`` randomly chosen ones with new frames before each
batch, so every frame is used a few times while it is in the pool (rendering costs a
few ms a frame, a training step far more) and a run sees tens of thousands of frames.

Both are pure and seeded: the pool's choices come from the generator it is given, the
source's frames from its own seed, so a run repeats exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError
from train.nav.data import SOURCE_RESOLUTION_PX, NavDataset


class FrameSource(Protocol):
    """An endless, deterministic sequence of labelled 448 px frames."""

    def take(self, n: int) -> NavDataset:
        """The next ``n`` frames of the sequence."""
        ...

    def describe(self) -> str:
        """One line for the training log and the manifest."""
        ...


class FramePool:
    """``size`` frames drawn from ``source``, ``refresh`` of them replaced per batch."""

    def __init__(
        self,
        source: FrameSource,
        size: int,
        refresh: int,
        rng: np.random.Generator,
        initial: NavDataset | None = None,
    ) -> None:
        """``initial``: the frames the pool held when a run stopped (it resumes with
        them instead of taking ``size`` new ones)."""
        if size < 1 or refresh < 0 or refresh > size:
            raise ConfigError(
                f"frame pool: need 1 <= size and 0 <= refresh <= size, got {size}, {refresh}"
            )
        self.source = source
        self.refresh = refresh
        self.rng = rng
        self.data = source.take(size) if initial is None else initial
        if len(self.data) != size or self.data.images.shape[1:] != (
            SOURCE_RESOLUTION_PX,
            SOURCE_RESOLUTION_PX,
        ):
            raise ConfigError(
                f"frame source {source.describe()}: asked for {size} frames of "
                f"{SOURCE_RESOLUTION_PX} px, got {self.data.images.shape}"
            )
        self.frames_seen = size

    def __len__(self) -> int:
        return len(self.data)

    def batch_index(
        self,
        batch_size: int,
        weigh: Callable[[npt.NDArray[np.float32]], npt.NDArray[np.float64]] | None = None,
    ) -> npt.NDArray[np.int64]:
        """Refresh the pool, then choose a batch (without repeats) from it; ``weigh``
        maps the pool's steering labels to the probabilities of drawing each frame."""
        if self.refresh:
            slots = self.rng.choice(len(self.data), size=self.refresh, replace=False)
            fresh = self.source.take(self.refresh)
            self.data.images[slots] = fresh.images
            self.data.steering_rad[slots] = fresh.steering_rad
            self.data.collision[slots] = fresh.collision
            if (self.data.road_pose is None) != (fresh.road_pose is None):
                # A slot refreshed without its target would keep the old frame's pose.
                raise ConfigError(
                    f"frame source {self.source.describe()}: its frames came with and "
                    "without a road pose"
                )
            if self.data.road_pose is not None and fresh.road_pose is not None:
                self.data.road_pose[slots] = fresh.road_pose
            self.frames_seen += self.refresh
        p = None if weigh is None else weigh(self.data.steering_rad)
        return self.rng.choice(len(self.data), size=batch_size, replace=False, p=p).astype(np.int64)
