"""``a3d hil replay LOG.mcap``: the onboard decision core again on a flight's inputs.

As openpilot's process replay, the onboard app's own objects are driven from what the
log recorded and their outputs are compared with what the flight produced:

* the model: every decision made again on its recorded frame, with the action that
  produced it and at the place it ran (on the edge: the image as the edge sees it,
  ``a3d.nav.edge_view``);
* the scheduler runtime (``replay_scheduler``): fed the recorded decisions, allocation
  pushes, transfers and (re-run) complexity probes, it must reach every recorded state
  and choose every recorded action;
* the flight controller's supervisor and command law (``replay_control``): fed the
  recorded decisions, it must produce every recorded setpoint.

With frames logged as PNG (the default) the model sees exactly what it saw in flight, so
any difference beyond float noise means the decision logic, the command law or the model
changed. ``--json`` adds ``setpoints`` (how many were compared) and ``setpoint_max_diff``
(the largest difference, in m/s or rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np

from a3d import msgs
from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader
from a3d.nav.edge_view import edge_view
from a3d.nav.engines import NavEngine
from hil.scenario.replay_control import law_from_metadata, replay_control
from hil.scenario.replay_scheduler import replay_scheduler

STEERING_TOL_RAD = 1e-4
COLLISION_TOL = 1e-4


@dataclass
class ReplayReport:
    log: str
    decisions: int = 0
    frames_missing: int = 0
    steering_max_diff_rad: float = 0.0
    collision_max_diff: float = 0.0
    decision_mismatches: list[str] = field(default_factory=list)
    windows: int = 0
    action_mismatches: list[str] = field(default_factory=list)
    dynamics_max_diff: float = 0.0
    state_max_diff: float = 0.0
    setpoints: int = 0
    setpoint_max_diff: float = 0.0
    setpoint_mismatches: list[str] = field(default_factory=list)
    lossy_frames: bool = False
    command_law: str = ""  # the law the setpoints were replayed with
    damage_note: str = ""  # the log is damaged there: records lost, replay goes on

    @property
    def ok(self) -> bool:
        return (
            not self.decision_mismatches
            and not self.action_mismatches
            and not self.setpoint_mismatches
            and self.decisions > 0
        )

    def text(self) -> str:
        verdict = "reproduced" if self.ok else "DIFFERS"
        lines = [
            f"{self.log}: {verdict}",
            f"  decisions: {self.decisions} re-run, max |d steering| "
            f"{self.steering_max_diff_rad:.2e} rad, max |d collision| "
            f"{self.collision_max_diff:.2e}, {len(self.decision_mismatches)} beyond tolerance, "
            f"{self.frames_missing} without a recorded frame",
            f"  scheduler: {self.windows} windows re-run, "
            f"{len(self.action_mismatches)} differ, max relative state difference "
            f"{self.state_max_diff:.2e}",
            f"  control ({self.command_law} law): {self.setpoints} setpoints re-run, "
            f"{len(self.setpoint_mismatches)} differ, max |d| {self.setpoint_max_diff:.2e}",
        ]
        if self.lossy_frames:
            lines.append("  note: frames were logged as JPEG, so small differences are expected")
        if self.damage_note:
            lines.append(
                f"  note: log {self.damage_note}; "
                "what follows the lost records may differ for that alone"
            )
        found = self.decision_mismatches + self.action_mismatches + self.setpoint_mismatches
        lines += [f"  - {m}" for m in found[:20]]
        return "\n".join(lines)


def _as_input(image: np.ndarray, d: msgs.NavDecision, engine: NavEngine) -> tuple[np.ndarray, int]:
    """The image the model saw for decision ``d``, and at which resolution (the one the
    weight set serves for the action's)."""
    r = engine.served_px(d.action.resolution_px)
    if d.location != msgs.Location.LOCATION_EDGE:
        return image, r
    return edge_view(image, r, d.action.jpeg_quality, engine.crop).image, r


def weights_of_log(log: str | Path | FlightLogReader) -> Path | None:
    """The weight set a flight flew, from its log's metadata (None: the shipped one). A
    folder that is not here is a ConfigError naming it. Give the reader the replay will
    use, so a damaged log is read (and its damage reported) once."""
    reader = log if isinstance(log, FlightLogReader) else FlightLogReader(log)
    log_path = reader.path
    named = reader.flight_metadata().get("weights", "shipped")
    if named in ("", "shipped"):
        return None
    if not Path(named).is_dir():
        raise ConfigError(
            f"{log_path} was flown with the weight set {named}, which is not here: give "
            "--weights DIR"
        )
    return Path(named)


def replay(
    log_path: str | Path | FlightLogReader,
    engine: NavEngine,
    steering_tol_rad: float | None = None,
    collision_tol: float | None = None,
    command_law: str | None = None,
    **law_override: float,
) -> ReplayReport:
    """Replay a flight log; ``command_law`` and ``law_override`` (``v_max_m_s``,
    ``yaw_gain_per_s``, ``altitude_m``) replace what the log's metadata says the law
    flew with."""
    reader = log_path if isinstance(log_path, FlightLogReader) else FlightLogReader(log_path)
    report = ReplayReport(str(reader.path))
    frames = {r.time_ns: r.msg for r in reader.messages("/camera/image")}
    if not frames:
        why = (
            f"log {reader.damage_note}"  # the real cause, not a guess
            if reader.damage
            else "the flight was logged with --log-frames none?"
        )
        raise ConfigError(
            f"{reader.path}: no readable frames (/camera/image): nothing to replay ({why})"
        )
    report.damage_note = reader.damage_note
    report.lossy_frames = any(getattr(f, "format", "") != "png" for f in frames.values())

    def frame_at(capture_time_ns: int) -> np.ndarray | None:
        f = frames.get(capture_time_ns)
        if f is None:
            return None
        img = cv2.imdecode(np.frombuffer(f.data, np.uint8), cv2.IMREAD_GRAYSCALE)  # type: ignore[attr-defined]
        return None if img is None else np.asarray(img, np.uint8)

    s_tol = steering_tol_rad or (0.05 if report.lossy_frames else STEERING_TOL_RAD)
    c_tol = collision_tol or (0.05 if report.lossy_frames else COLLISION_TOL)
    decisions = [
        r.msg for r in reader.messages("/nav/decision") if isinstance(r.msg, msgs.NavDecision)
    ]
    for d in decisions:
        if not math.isfinite(d.steering_rad):
            continue
        img = frame_at(d.capture_time_ns)
        if img is None:
            report.frames_missing += 1
            continue
        x, r = _as_input(img, d, engine)
        out = engine.infer(x, r)
        ds, dc = abs(out.steering_rad - d.steering_rad), abs(out.collision_prob - d.collision_prob)
        report.decisions += 1
        report.steering_max_diff_rad = max(report.steering_max_diff_rad, ds)
        report.collision_max_diff = max(report.collision_max_diff, dc)
        if ds > s_tol or dc > c_tol:
            report.decision_mismatches.append(
                f"decision on frame {d.frame_sequence}: steering {d.steering_rad:+.4f} -> "
                f"{out.steering_rad:+.4f}, collision {d.collision_prob:.4f} -> "
                f"{out.collision_prob:.4f}"
            )
    sched = replay_scheduler(
        _msgs(reader, "/scheduler/state", msgs.SchedulerState),
        _msgs(reader, "/scheduler/action", msgs.SchedulerAction),
        decisions,
        _msgs(reader, "/edge/allocation", msgs.EdgeAllocation),
        _msgs(reader, "/link/sample", msgs.LinkSample),
        frame_at,
        engine,
    )
    report.windows, report.action_mismatches = sched.windows, sched.mismatches
    report.dynamics_max_diff, report.state_max_diff = sched.dynamics_max_diff, sched.state_max_diff
    law, altitude = law_from_metadata(reader.flight_metadata(), command_law, **law_override)
    report.command_law = law.law
    control = replay_control(
        decisions, _msgs(reader, "/control/setpoint", msgs.VelocitySetpoint), law, altitude
    )
    report.setpoints = control.setpoints
    report.setpoint_max_diff = control.setpoint_max_diff
    report.setpoint_mismatches = control.mismatches
    return report


M = TypeVar("M")


def _msgs(reader: FlightLogReader, topic: str, kind: type[M]) -> list[M]:
    return [r.msg for r in reader.messages(topic) if isinstance(r.msg, kind)]
