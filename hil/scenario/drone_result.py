"""One real-time drone of a HIL flight (:mod:`hil.scenario.runner`): its parts and
endpoints while it flies, and after it has landed its final log and summary."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from a3d import msgs
from a3d.bus import Subscriber
from a3d.errors import A3DError
from a3d.safe_output import partial_path
from hil.scenario.processes import Child
from sim.flight.monitor import FlightMonitor
from sim.flight.spec import DroneSummary, FlightSpec
from sim.world.route import Route


@dataclass
class DroneRun:
    index: int
    drone_id: str
    start_s_m: float
    trace: str
    trace_offset_s: float
    mavlink_port: int
    pose_endpoint: str
    frame_endpoint: str
    link_port: int
    raw_log: Path
    final_log: Path
    monitor: FlightMonitor
    onboard: Child | None = None
    subscriber: Subscriber[msgs.VehicleState] | None = None
    stop_sent_ns: int = 0

    @property
    def flew(self) -> bool:
        """Its onboard app left a flight log to analyse (whole, or cut as NAME.partial)."""
        return self.raw_log.exists() or partial_path(self.raw_log).exists()


def finish_drone(
    d: DroneRun, route: Route, spec: FlightSpec, proc_dir: Path, killed: Mapping[str, int]
) -> DroneSummary:
    """Write the drone's final log (ground truth and QoN added to its raw log, atomically)
    and its summary. ``killed``: the parts killed on purpose, and when."""
    from sim.flight.analysis import RunnerVerdict, analyse_flight, drone_summary
    from sim.flight.world_view import ground_truth_world

    m = d.monitor
    end_reason = m.reason
    # An app that was killed (or crashed) left its log as NAME.partial, never closed.
    raw = d.raw_log if d.raw_log.exists() else partial_path(d.raw_log)
    if not raw.exists():
        raise A3DError(
            f"{d.drone_id}: the onboard app wrote no flight log; see "
            f"{proc_dir / (d.drone_id + '-onboard.log')}"
        )
    app_reason = onboard_exit_reason(raw)
    if end_reason.startswith("the onboard app exited") and app_reason:
        end_reason = f"{end_reason}: {app_reason}"
    d.final_log.parent.mkdir(parents=True, exist_ok=True)
    renderer, appearance, engine = ground_truth_world(route, spec)
    res = analyse_flight(
        raw,
        d.final_log,
        renderer,
        appearance,
        engine,
        end_ns=m.end_ns or None,
        verdict=RunnerVerdict.of(m, end_reason),
        metadata={
            "drone_id": d.drone_id,
            **{f"killed_{name}_ns": str(t) for name, t in killed.items()},
        },
    )
    engine.close()
    if raw != d.final_log:  # everything readable in it is in the final log now
        raw.unlink()
    code = d.onboard.returncode if d.onboard is not None else None
    return drone_summary(
        m,
        res.stats,
        res.qon,
        drone_id=d.drone_id,
        spec=spec,
        trace=d.trace,
        log_path=d.final_log,
        end_reason=end_reason,
        exit_code=code or 0,
    )


def onboard_exit_reason(raw_log: Path) -> str:
    """Why the onboard app ended, from its log's metadata ("" when it could not say)."""
    from a3d.flight_log import FlightLogReader

    try:
        return FlightLogReader(raw_log).metadata.get("a3d.onboard", {}).get("exit_reason", "")
    except A3DError:
        return ""
