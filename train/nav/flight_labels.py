"""A flight's decisions beside the geometric labels at the poses their frames were
captured from: what `a3d model flight-check` prints and `experiments/scripts/error_correlation.py`
fits an imperfect perceiver to."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError
from sim.world.labels import LabelConfig
from sim.world.route import Route


@dataclass(frozen=True)
class DecisionsVsLabels:
    route: Route
    s_m: npt.NDArray[np.float64]  # progress along the route at each capture pose
    label_rad: npt.NDArray[np.float64]  # the steering label there
    prediction_rad: npt.NDArray[np.float64]  # the decision's steering
    lateral_offset_m: npt.NDArray[np.float64]  # right of the centre line positive

    def __len__(self) -> int:
        return len(self.s_m)

    @property
    def error_rad(self) -> npt.NDArray[np.float64]:
        return self.prediction_rad - self.label_rad


def decisions_vs_labels(
    log_path: Path, route_name: str | None = None, labels: LabelConfig | None = None
) -> DecisionsVsLabels:
    """Every /nav/decision of a virtual or HIL flight log against the label at the true
    pose (/sim/vehicle_pose) nearest its capture time. ``route_name`` defaults to the
    route the log names."""
    from a3d.flight_log import FlightLogReader
    from sim.world.labels import labels_for
    from sim.world.route_io import load_route
    from train.nav.rollouts import pose_from_state

    log = FlightLogReader(log_path)
    name = route_name or log.flight_metadata().get("route")
    if not name:
        raise ConfigError(f"{log_path}: the log names no route; give --route")
    route = load_route(name)
    poses: list[Any] = [r.msg for r in log.messages("/sim/vehicle_pose")]
    decisions: list[Any] = [r.msg for r in log.messages("/nav/decision")]
    if not poses or not decisions:
        raise ConfigError(
            f"{log_path}: needs /sim/vehicle_pose and /nav/decision messages "
            f"(has {len(poses)} poses, {len(decisions)} decisions)"
        )
    stamps = np.array([p.timestamp_ns for p in poses])
    rows = []
    s_hint = None
    for d in decisions:
        i = int(np.clip(np.searchsorted(stamps, d.capture_time_ns), 0, len(poses) - 1))
        if i > 0 and abs(stamps[i - 1] - d.capture_time_ns) < abs(stamps[i] - d.capture_time_ns):
            i -= 1
        lab = labels_for(route, pose_from_state(poses[i]), s_hint_m=s_hint, config=labels)
        s_hint = lab.s_m
        rows.append((lab.s_m, lab.steering_rad, d.steering_rad, lab.lateral_offset_m))
    a = np.array(rows, dtype=np.float64)
    return DecisionsVsLabels(route, a[:, 0], a[:, 1], a[:, 2], a[:, 3])
