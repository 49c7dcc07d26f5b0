"""``a3d hil replay LOG.mcap``: the onboard pipeline again on a flight's recorded frames.

Open loop, as openpilot's process replay: every decision of the flight is made again on
its recorded frame, with the action that produced it and at the place it ran (on board:
the frame resized; on the edge: resized, JPEG-encoded at the action's quality and decoded,
as the edge sees it), and every scheduler window is decided again from the state
recorded for it; dynamics (Eq. 4) is recomputed from the window's decisions. The report
says how far the new outputs are from the recorded ones. With frames logged as PNG
(the default) the model sees exactly what it saw in flight, so any difference beyond
float noise means the decision logic or the model changed.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from a3d import msgs
from a3d.eie import dynamics
from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader
from a3d.nav.edge_view import edge_view
from a3d.nav.engines import NavEngine
from a3d.scheduler.actions import Action
from a3d.scheduler.observation import SchedulerObservation
from a3d.scheduler.policies import make_policy

STEERING_TOL_RAD = 1e-4
COLLISION_TOL = 1e-4
DYNAMICS_TOL = 1e-6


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
    lossy_frames: bool = False

    @property
    def ok(self) -> bool:
        return not self.decision_mismatches and not self.action_mismatches and self.decisions > 0

    def text(self) -> str:
        verdict = "reproduced" if self.ok else "DIFFERS"
        lines = [
            f"{self.log}: {verdict}",
            f"  decisions: {self.decisions} re-run, max |d steering| "
            f"{self.steering_max_diff_rad:.2e} rad, max |d collision| "
            f"{self.collision_max_diff:.2e}, {len(self.decision_mismatches)} beyond tolerance, "
            f"{self.frames_missing} without a recorded frame",
            f"  scheduler: {self.windows} windows re-decided, "
            f"{len(self.action_mismatches)} different actions, max |d dynamics| "
            f"{self.dynamics_max_diff:.2e}",
        ]
        if self.lossy_frames:
            lines.append("  note: frames were logged as JPEG, so small differences are expected")
        lines += [f"  - {m}" for m in (self.decision_mismatches + self.action_mismatches)[:20]]
        return "\n".join(lines)


def _as_input(image: np.ndarray, d: msgs.NavDecision) -> tuple[np.ndarray, int]:
    """The image the model saw for decision ``d``, and at which resolution."""
    r = d.action.resolution_px
    if d.location != msgs.Location.LOCATION_EDGE:
        return image, r
    return edge_view(image, r, d.action.jpeg_quality).image, r


def replay(
    log_path: str | Path,
    engine: NavEngine,
    steering_tol_rad: float | None = None,
    collision_tol: float | None = None,
) -> ReplayReport:
    reader = FlightLogReader(log_path)
    report = ReplayReport(str(log_path))
    frames = {r.time_ns: r.msg for r in reader.messages("/camera/image")}
    if not frames:
        raise ConfigError(
            f"{log_path}: no recorded frames (/camera/image): nothing to replay "
            "(the flight was logged with --log-frames none?)"
        )
    report.lossy_frames = any(getattr(f, "format", "") != "png" for f in frames.values())
    s_tol = steering_tol_rad or (0.05 if report.lossy_frames else STEERING_TOL_RAD)
    c_tol = collision_tol or (0.05 if report.lossy_frames else COLLISION_TOL)
    decisions = [
        r.msg for r in reader.messages("/nav/decision") if isinstance(r.msg, msgs.NavDecision)
    ]
    for d in decisions:
        if not math.isfinite(d.steering_rad):
            continue
        f = frames.get(d.capture_time_ns)
        if f is None:
            report.frames_missing += 1
            continue
        img = cv2.imdecode(
            np.frombuffer(f.data, np.uint8),  # type: ignore[attr-defined]
            cv2.IMREAD_GRAYSCALE,
        )
        if img is None:
            report.frames_missing += 1
            continue
        x, r = _as_input(np.asarray(img, np.uint8), d)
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
    _replay_scheduler(reader, decisions, report)
    return report


def _replay_scheduler(
    reader: FlightLogReader, decisions: list[msgs.NavDecision], report: ReplayReport
) -> None:
    states = [r.msg for r in reader.messages("/scheduler/state")]
    actions = [r.msg for r in reader.messages("/scheduler/action")]
    if not actions:
        return
    policy_name = actions[0].policy  # type: ignore[attr-defined]
    fixed = None
    if policy_name.startswith("fixed:"):
        policy_name, fixed = "fixed", Action.parse(policy_name.removeprefix("fixed:"))
    try:
        policy = make_policy(policy_name, action=fixed)
    except ConfigError as exc:
        report.action_mismatches.append(f"cannot rebuild policy {policy_name!r}: {exc}")
        return
    ready = sorted((d.ready_time_ns, d) for d in decisions if math.isfinite(d.steering_rad))
    keys = [k for k, _ in ready]
    prev_t = None
    for st, act in zip(states, actions, strict=False):
        assert isinstance(st, msgs.SchedulerState) and isinstance(act, msgs.SchedulerAction)
        report.windows += 1
        obs = SchedulerObservation(
            st.complexity,
            st.dynamics,
            st.bandwidth_mbit_s,
            st.edge_cores,
            st.steering_rad,
            st.collision_prob,
        )
        again = policy.act(obs)
        if again != Action.from_proto(act):
            report.action_mismatches.append(
                f"window at {st.timestamp_ns / 1e9:.1f} s: {Action.from_proto(act).label} "
                f"-> {again.label}"
            )
        if prev_t is not None and math.isfinite(st.dynamics):
            lo, hi = bisect.bisect_left(keys, prev_t), bisect.bisect_left(keys, st.timestamp_ns)
            window = [d for _, d in ready[lo:hi]]
            if window:
                d_again = dynamics(
                    [d.steering_rad for d in window], [d.collision_prob for d in window]
                )
                report.dynamics_max_diff = max(report.dynamics_max_diff, abs(d_again - st.dynamics))
                if abs(d_again - st.dynamics) > DYNAMICS_TOL:
                    report.action_mismatches.append(
                        f"window at {st.timestamp_ns / 1e9:.1f} s: dynamics "
                        f"{st.dynamics:.6f} -> {d_again:.6f}"
                    )
        prev_t = st.timestamp_ns
