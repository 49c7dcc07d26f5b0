"""The fault matrix: each part of a flight killed mid-flight, in real and in virtual time,
and what the drone did about it.

For every (part, clock) one flight with ``--kill PART@S``; its row says how the flight
ended, how many decisions after the kill fell back to on-board inference, the longest
gap in the setpoint stream, whether the log is whole (readable, with its post-flight
analysis and the onboard app's statistics) and the exit code ``a3d hil run`` gives.
``scripts/fault_matrix.py`` prints it as the markdown table of docs/hil.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from a3d import msgs
from a3d.clock import NS_PER_S
from a3d.errors import A3DError
from a3d.flight_log import FlightLogReader
from hil.scenario.runner import run_flight
from sim.flight.spec import FlightSpec

PARTS: tuple[str, ...] = ("edge", "link", "camera", "autopilot")
CLOCKS: tuple[str, ...] = ("real", "virtual")


@dataclass(frozen=True)
class FaultRow:
    part: str
    clock: str
    kill_s: float
    completed: bool
    end_reason: str
    decisions_after_kill: int
    fallbacks_after_kill: int
    max_setpoint_gap_s: float
    log_complete: bool
    exit_code: int

    def markdown(self) -> str:
        return (
            f"| {self.part} | {self.clock} | {'completed' if self.completed else 'ended'}: "
            f"{self.end_reason} | {self.fallbacks_after_kill} of {self.decisions_after_kill} | "
            f"{self.max_setpoint_gap_s * 1e3:.0f} ms | {'yes' if self.log_complete else 'NO'} | "
            f"{self.exit_code} |"
        )


HEADER = (
    "| part killed | clock | the flight | decisions after the kill on board (fell back) "
    "| longest setpoint gap | log complete | exit |\n|---|---|---|---|---|---|---|"
)


def fly_with_fault(spec: FlightSpec, part: str, kill_s: float, clock: str) -> FaultRow:
    s = dataclasses.replace(spec, clock=clock, kills=((part, kill_s),))
    summary = run_flight(s)
    log_ok = True
    decisions: list[msgs.NavDecision] = []
    gap = float("nan")
    # both clocks note the kill's time in the log (S s after take-off)
    t_kill = round(kill_s * NS_PER_S)
    try:
        log = FlightLogReader(summary.log_path)
        killed = [v for k, v in log.flight_metadata().items() if k.startswith("killed_")]
        if killed:
            t_kill = int(killed[0])
        decisions = [
            r.msg for r in log.messages("/nav/decision") if isinstance(r.msg, msgs.NavDecision)
        ]
        sp = np.array([r.time_ns for r in log.messages("/control/setpoint")], np.int64)
        gap = float(np.diff(sp).max() / NS_PER_S) if sp.size > 1 else float("nan")
        log_ok = log.count("/analysis/truth") > 0 and bool(log.flight_metadata())
        if clock == "real":
            log_ok = log_ok and "a3d.onboard" in log.metadata
    except A3DError:
        log_ok = False
    after = [d for d in decisions if d.capture_time_ns >= t_kill]
    return FaultRow(
        part,
        clock,
        kill_s,
        summary.completed,
        summary.end_reason,
        len(after),
        sum(d.fallback != msgs.NavDecision.FALLBACK_NONE for d in after),
        gap,
        log_ok,
        summary.exit_code,
    )


def fault_matrix(
    spec: FlightSpec,
    kill_s: float,
    out_dir: Path,
    parts: Sequence[str] = PARTS,
    clocks: Sequence[str] = CLOCKS,
) -> list[FaultRow]:
    rows = []
    for clock in clocks:
        for part in parts:
            s = dataclasses.replace(spec, log=out_dir / f"{part}-{clock}.mcap")
            rows.append(fly_with_fault(s, part, kill_s, clock))
    return rows
