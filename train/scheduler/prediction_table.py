"""The offline prediction table the numerical environment looks decisions up in.

For every frame of recorded flights along routes it holds the navigation model's
steering and collision outputs for each of the 12 scheduler actions (3 resolutions x
{onboard raw, edge JPEG 95/60/10}) and the JPEG size each edge action would send. The
ground truth of a decision is the 448 px / JPEG-95 column at the frame nearest to when
the decision is applied (ARCHITECTURE.md, "One decision, end to end").

Stored as one compressed ``.npz``: outputs as float16 (steering is kept to ~1e-3 rad,
two orders below the QoN threshold), sizes as uint32, frames of all flights
concatenated with per-flight offsets.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from a3d.eie import ALPHA
from a3d.errors import ConfigError
from a3d.scheduler.actions import ACTIONS, N_ACTIONS, OFFLOAD_448_Q95, Action

TRUTH_ACTION = OFFLOAD_448_Q95.index  # the 448 px / JPEG 95 column
SPLITS = ("train", "eval")
FORMAT_VERSION = 1


@dataclass(frozen=True)
class PredictionTable:
    fps: float
    steering_rad: npt.NDArray[np.float16]  # (frames, 12)
    collision_prob: npt.NDArray[np.float16]  # (frames, 12)
    jpeg_bytes: npt.NDArray[np.uint32]  # (frames, 12); 0 for onboard actions
    flight_start: npt.NDArray[np.int64]  # (flights + 1,) frame offsets
    flight_route: tuple[str, ...]
    flight_split: tuple[str, ...]  # "train" or "eval"
    flight_speed_m_s: tuple[float, ...]
    meta: dict[str, Any] = field(default_factory=dict)
    # Per frame, float64 for the simulator's hot loop:
    truth_rad: npt.NDArray[np.float64] = field(init=False, repr=False, compare=False)
    complexity: npt.NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.steering_rad.shape[0]
        for name, arr in (
            ("steering_rad", self.steering_rad),
            ("collision_prob", self.collision_prob),
            ("jpeg_bytes", self.jpeg_bytes),
        ):
            if arr.shape != (n, N_ACTIONS):
                raise ConfigError(
                    f"prediction table: {name} has shape {arr.shape}, expected ({n}, {N_ACTIONS})"
                )
        fs = self.flight_start
        if fs.ndim != 1 or fs.size < 2 or fs[0] != 0 or fs[-1] != n or (np.diff(fs) <= 0).any():
            raise ConfigError("prediction table: flight_start must rise from 0 to the frame count")
        nf = fs.size - 1
        if not (
            len(self.flight_route) == len(self.flight_split) == len(self.flight_speed_m_s) == nf
        ):
            raise ConfigError("prediction table: one route, split and speed per flight")
        bad = [s for s in self.flight_split if s not in SPLITS]
        if bad:
            raise ConfigError(f"prediction table: unknown split {bad[0]!r} (use {SPLITS})")
        if not self.fps > 0:
            raise ConfigError(f"prediction table: fps must be > 0, got {self.fps}")
        if not (np.isfinite(self.steering_rad).all() and np.isfinite(self.collision_prob).all()):
            raise ConfigError("prediction table: outputs must be finite")
        st = self.steering_rad.astype(np.float64)
        co = self.collision_prob.astype(np.float64)
        hi, lo = Action(448, False).index, Action(112, False).index
        # Eq. (3) at every frame: what an idle-time probe at 448 and 112 px would measure
        comp = np.abs(st[:, hi] - st[:, lo]) + ALPHA * np.abs(co[:, hi] - co[:, lo])
        object.__setattr__(self, "truth_rad", np.ascontiguousarray(st[:, TRUTH_ACTION]))
        object.__setattr__(self, "complexity", comp)

    @property
    def n_frames(self) -> int:
        return int(self.steering_rad.shape[0])

    @property
    def n_flights(self) -> int:
        return int(self.flight_start.size - 1)

    def flights(self, split: str | None = None) -> list[int]:
        return [i for i in range(self.n_flights) if split is None or self.flight_split[i] == split]

    def flight_frames(self, flight: int) -> tuple[int, int]:
        return int(self.flight_start[flight]), int(self.flight_start[flight + 1])

    def duration_s(self, flight: int) -> float:
        a, b = self.flight_frames(flight)
        return (b - a) / self.fps

    def median_jpeg_bytes(self, split: str | None = None) -> dict[tuple[int, int], float]:
        rows = (
            np.concatenate([np.arange(*self.flight_frames(f)) for f in self.flights(split)])
            if split
            else np.arange(self.n_frames)
        )
        return {
            (a.resolution_px, a.jpeg_quality): float(np.median(self.jpeg_bytes[rows, a.index]))
            for a in ACTIONS
            if a.offload
        }

    def save(self, path: str | Path) -> None:
        meta = dict(self.meta, format_version=FORMAT_VERSION)
        with Path(path).open("wb") as f:
            np.savez_compressed(
                f,
                fps=np.array(self.fps),
                steering_rad=self.steering_rad.astype(np.float16),
                collision_prob=self.collision_prob.astype(np.float16),
                jpeg_bytes=self.jpeg_bytes.astype(np.uint32),
                flight_start=self.flight_start.astype(np.int64),
                flight_route=np.array(self.flight_route),
                flight_split=np.array(self.flight_split),
                flight_speed_m_s=np.array(self.flight_speed_m_s, dtype=np.float64),
                meta_json=np.array(json.dumps(meta, sort_keys=True)),
            )

    @classmethod
    def load(cls, path: str | Path) -> PredictionTable:
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                meta = json.loads(str(z["meta_json"]))
                if meta.get("format_version") != FORMAT_VERSION:
                    raise ConfigError(
                        f"{p}: prediction table format {meta.get('format_version')}, "
                        f"expected {FORMAT_VERSION}: regenerate it "
                        "(scripts/make_prediction_table.py)"
                    )
                return cls(
                    fps=float(z["fps"]),
                    steering_rad=z["steering_rad"],
                    collision_prob=z["collision_prob"],
                    jpeg_bytes=z["jpeg_bytes"],
                    flight_start=z["flight_start"],
                    flight_route=tuple(str(s) for s in z["flight_route"]),
                    flight_split=tuple(str(s) for s in z["flight_split"]),
                    flight_speed_m_s=tuple(float(v) for v in z["flight_speed_m_s"]),
                    meta=meta,
                )
        except FileNotFoundError:
            raise ConfigError(f"no prediction table at {p}") from None
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError(f"{p}: not a prediction table ({exc})") from None
