"""The mock PX4 as one object: airframe, battery, parameters, faults, and the current boot.

:class:`MockPx4` is what persists across an autopilot reboot (the airframe keeps flying,
or falling; the battery keeps its charge; parameters are saved), with one
:class:`~hil.autopilot.commander.Commander` per boot. Faults land here. Pure, like the
rest of the core: ``step(t_s)`` advances the simulation, nothing reads a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from a3d.geo import GeoOrigin
from a3d.msgs.vehicle_pb2 import AutopilotFault
from hil.autopilot.battery import Battery, BatteryConfig
from hil.autopilot.commander import Commander
from hil.autopilot.events import MavResult, ModeChange, Outcome, Severity, StatusText
from hil.autopilot.faults import (
    DEFAULT_LINK_LOSS_S,
    DEFAULT_REBOOT_S,
    FaultSchedule,
    kind_name,
    validate,
)
from hil.autopilot.params import ParamTable
from sim.dynamics import Command, Multirotor, State


@dataclass(frozen=True)
class StartPose:
    north_m: float = 0.0
    east_m: float = 0.0
    yaw_rad: float = 0.0


@dataclass
class FaultState:
    """Faults in force: each until a simulation time (inf = until cleared)."""

    gps_lost_until_s: float = -math.inf
    rc_lost_until_s: float = -math.inf
    link_down_until_s: dict[str, float] = field(default_factory=dict)  # "" = every link


class MockPx4:
    def __init__(
        self,
        params: ParamTable,
        airframe: Multirotor,
        origin: GeoOrigin,
        *,
        battery: BatteryConfig | None = None,
        start: StartPose | None = None,
        schedule: FaultSchedule | None = None,
        t_s: float = 0.0,
    ) -> None:
        self.params = params
        self.airframe = airframe
        self.origin = origin
        self.battery = Battery(battery or BatteryConfig())
        start = start or StartPose()
        airframe.reset(
            State(t_s=t_s, position_ned_m=(start.north_m, start.east_m, 0.0), yaw_rad=start.yaw_rad)
        )
        self.commander: Commander | None = Commander(params, airframe, self.battery, t_s)
        self.boot_t_s = t_s
        self.booting_until_s = -math.inf
        self.boots = 1
        self.faults = FaultState()
        self.schedule = schedule or FaultSchedule([])
        self.first_takeoff_s: float | None = None
        self.t_s = t_s
        # Outputs of the commanders of past boots are kept here so none is lost at a reboot.
        self._statustexts: list[StatusText] = []
        self._mode_changes: list[ModeChange] = []
        self.fault_log: list[tuple[float, str]] = []

    # --- queries --------------------------------------------------------------------------

    @property
    def up(self) -> bool:
        """Whether the autopilot is running (not in the middle of a reboot)."""
        return self.commander is not None

    def boot_time_s(self) -> float:
        """Time since this boot (time_boot_ms of every message)."""
        return self.t_s - self.boot_t_s

    def link_up(self, link: str, t_s: float) -> bool:
        down = self.faults.link_down_until_s
        return all(t_s >= down.get(name, -math.inf) for name in ("", link))

    def drain_statustexts(self) -> list[StatusText]:
        out = self._statustexts
        if self.commander is not None:
            out += self.commander.statustexts
            self.commander.statustexts = []
        self._statustexts = []
        return out

    def drain_mode_changes(self) -> list[ModeChange]:
        out = self._mode_changes
        if self.commander is not None:
            out += self.commander.mode_changes
            self.commander.mode_changes = []
        self._mode_changes = []
        return out

    # --- the clock ------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        if t_s <= self.t_s:
            return
        self.t_s = t_s
        for f in self.schedule.due(t_s, self.first_takeoff_s):
            out = self.inject(f.fault, t_s)
            self.fault_log.append((t_s, f"scheduled {f.spec}: {out.text}"))
        c = self.commander
        if c is None:
            # Rebooting: no autopilot, no thrust. A vehicle in the air falls.
            self.airframe.advance(Command(motors_on=False), t_s)
            if t_s >= self.booting_until_s:
                self._boot(t_s)
            return
        c.set_gps(t_s >= self.faults.gps_lost_until_s)
        c.set_rc(t_s >= self.faults.rc_lost_until_s, t_s)
        c.step(t_s)
        if self.first_takeoff_s is None and c.took_off:
            self.first_takeoff_s = t_s

    def _boot(self, t_s: float) -> None:
        self.commander = Commander(self.params, self.airframe, self.battery, t_s)
        self.boot_t_s = t_s
        self.boots += 1
        self.commander.statustexts.append(
            StatusText(Severity.INFO, f"Autopilot booted (boot {self.boots})")
        )

    # --- faults ---------------------------------------------------------------------------

    def inject(self, fault: AutopilotFault, t_s: float) -> Outcome:
        """Apply a fault now; the outcome's text says what happened."""
        why = validate(fault)
        if why:
            return Outcome(MavResult.DENIED, why)
        self.step(t_s)
        k, d = fault.kind, fault.duration_s
        name = kind_name(k)
        c = self.commander
        if k == AutopilotFault.PILOT_TAKEOVER:
            if c is None:
                return Outcome(MavResult.TEMPORARILY_REJECTED, "the autopilot is rebooting")
            out = c.pilot_takeover()
            text = out.text or f"pilot switched to {c.mode.name}"
            return self._logged(t_s, name, Outcome(out.result, text))
        if k == AutopilotFault.LINK_LOSS:
            d = d or DEFAULT_LINK_LOSS_S
            self.faults.link_down_until_s[fault.link] = t_s + d
            where = f"link {fault.link!r}" if fault.link else "every link"
            return self._logged(
                t_s, name, Outcome(MavResult.ACCEPTED, f"{where} silent for {d:g} s")
            )
        if k == AutopilotFault.GPS_LOSS:
            self.faults.gps_lost_until_s = t_s + d if d else math.inf
            return self._logged(t_s, name, Outcome(MavResult.ACCEPTED, f"GNSS lost{_for(d)}"))
        if k == AutopilotFault.RC_LOSS:
            self.faults.rc_lost_until_s = t_s + d if d else math.inf
            return self._logged(t_s, name, Outcome(MavResult.ACCEPTED, f"RC lost{_for(d)}"))
        if k == AutopilotFault.LOW_BATTERY:
            self.battery.set_remaining(fault.battery_remaining_frac)
            pct = self.battery.remaining_frac * 100
            return self._logged(t_s, name, Outcome(MavResult.ACCEPTED, f"battery at {pct:.0f}%"))
        if k == AutopilotFault.REBOOT:
            self.reboot(t_s, d or DEFAULT_REBOOT_S)
            return self._logged(
                t_s,
                name,
                Outcome(MavResult.ACCEPTED, f"rebooting, down {d or DEFAULT_REBOOT_S:g} s"),
            )
        if k == AutopilotFault.CLEAR:
            self.faults = FaultState()
            return self._logged(t_s, name, Outcome(MavResult.ACCEPTED, "all faults cleared"))
        return Outcome(MavResult.UNSUPPORTED, f"fault {name} is not supported")

    def _logged(self, t_s: float, name: str, out: Outcome) -> Outcome:
        self.fault_log.append((t_s, f"{name}: {out.text}"))
        return out

    def reboot(self, t_s: float, downtime_s: float) -> None:
        """The autopilot goes away for ``downtime_s`` and comes back disarmed."""
        c = self.commander
        if c is None:
            return
        c.statustexts.append(StatusText(Severity.CRITICAL, "Rebooting"))
        self._statustexts += c.statustexts
        self._mode_changes += c.mode_changes
        self.commander = None
        self.booting_until_s = t_s + downtime_s


def _for(d: float) -> str:
    return f" for {d:g} s" if d else " until cleared"
