"""Build a prediction table: run the shipped model on recorded frames in all 12 ways.

For each frame: at each resolution the model's crop/resize/grayscale of the frame
(``a3d.nav.preprocess.resize_gray``, as on board), then

* onboard: inference on that raw image;
* edge q95/q60/q10: the image as the edge sees it (``a3d.nav.edge_view``: JPEG at q on
  board, decoded on the edge), inference on the decoded image; the JPEG's size is
  recorded.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from a3d.errors import A3DError
from a3d.nav.edge_view import jpeg_roundtrip_gray
from a3d.nav.preprocess import resize_gray
from a3d.scheduler.actions import ACTIONS, JPEG_QUALITIES, N_ACTIONS, RESOLUTIONS_PX, Action
from train.scheduler.prediction_table import PredictionTable

if TYPE_CHECKING:
    from a3d.nav.engines import NavEngine


@dataclass(frozen=True)
class RecordedFlight:
    """Frames of one flight at ``fps`` (every frame, in order), and where it flew."""

    route: str
    split: str
    speed_m_s: float
    frames: Iterable[npt.NDArray[np.uint8]]


def frame_predictions(
    engine: NavEngine, frame: npt.NDArray[np.uint8]
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.uint32]]:
    """(steering, collision, JPEG bytes) of one frame for the 12 actions, in action order."""
    steer = np.zeros(N_ACTIONS, np.float32)
    coll = np.zeros(N_ACTIONS, np.float32)
    size = np.zeros(N_ACTIONS, np.uint32)
    for r in RESOLUTIONS_PX:
        gray = resize_gray(frame, r)
        out = engine.infer_resized(gray)
        i = Action(r, False).index
        steer[i], coll[i] = out.steering_rad, out.collision_prob
        for q in JPEG_QUALITIES:
            view = jpeg_roundtrip_gray(gray, q)
            out = engine.infer_resized(view.image)
            i = Action(r, True, q).index
            steer[i], coll[i], size[i] = out.steering_rad, out.collision_prob, view.jpeg_bytes
    return steer, coll, size


def build_table(
    engine: NavEngine,
    flights: Iterable[RecordedFlight],
    fps: float,
    meta: dict[str, Any],
    progress: Iterator[None] | None = None,
) -> PredictionTable:
    steer: list[npt.NDArray[np.float32]] = []
    coll: list[npt.NDArray[np.float32]] = []
    size: list[npt.NDArray[np.uint32]] = []
    starts = [0]
    routes: list[str] = []
    splits: list[str] = []
    speeds: list[float] = []
    for fl in flights:
        n = 0
        for frame in fl.frames:
            s, c, b = frame_predictions(engine, frame)
            steer.append(s)
            coll.append(c)
            size.append(b)
            n += 1
            if progress is not None:
                next(progress, None)
        if n == 0:
            raise A3DError(f"flight on {fl.route!r} recorded no frames")
        starts.append(starts[-1] + n)
        routes.append(fl.route)
        splits.append(fl.split)
        speeds.append(fl.speed_m_s)
    assert len(ACTIONS) == N_ACTIONS
    return PredictionTable(
        fps=fps,
        steering_rad=np.stack(steer).astype(np.float16),
        collision_prob=np.stack(coll).astype(np.float16),
        jpeg_bytes=np.stack(size),
        flight_start=np.asarray(starts, dtype=np.int64),
        flight_route=tuple(routes),
        flight_split=tuple(splits),
        flight_speed_m_s=tuple(speeds),
        meta=meta,
    )
