"""Fault injection: the faults the mock knows, and schedules of them from the command line.

A fault is an :class:`a3d.msgs.AutopilotFault`, the same message the control socket
carries, so a scheduled fault and one sent at run time take the same path. On the command
line a fault is ``KIND@WHEN[:ARG]``:

* ``KIND``: ``takeover``, ``link_loss``, ``gps_loss``, ``rc_loss``, ``low_battery``,
  ``reboot``, ``clear``;
* ``WHEN``: seconds of simulation time (``12.5``), or seconds after the first take-off
  (``air+10``);
* ``ARG``: the duration in seconds for the losses and the reboot (``link_loss@air+5:3``),
  the remaining charge for ``low_battery`` (``low_battery@air+8:0.06``); a link loss may
  name its link after a slash (``link_loss@20:3/offboard``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from a3d.errors import ConfigError
from a3d.msgs.vehicle_pb2 import AutopilotFault

Kind = AutopilotFault.Kind

KINDS: dict[str, AutopilotFault.Kind] = {
    "takeover": AutopilotFault.PILOT_TAKEOVER,
    "link_loss": AutopilotFault.LINK_LOSS,
    "gps_loss": AutopilotFault.GPS_LOSS,
    "rc_loss": AutopilotFault.RC_LOSS,
    "low_battery": AutopilotFault.LOW_BATTERY,
    "reboot": AutopilotFault.REBOOT,
    "clear": AutopilotFault.CLEAR,
}
DEFAULT_LINK_LOSS_S = 5.0
DEFAULT_REBOOT_S = 3.0
DEFAULT_LOW_BATTERY_FRAC = 0.06  # below PX4's default critical level (BAT_CRIT_THR 0.07)


def kind_name(kind: int) -> str:
    for name, k in KINDS.items():
        if k == kind:
            return name
    return f"kind {kind}"


def validate(fault: AutopilotFault) -> str:
    """Why ``fault`` cannot be applied, or "" when it can."""
    if fault.kind not in KINDS.values():
        return f"unknown fault kind {fault.kind}"
    if not math.isfinite(fault.duration_s) or fault.duration_s < 0:
        return f"duration {fault.duration_s} s must be a number >= 0"
    if fault.kind == AutopilotFault.LOW_BATTERY:
        f = fault.battery_remaining_frac
        if not (math.isfinite(f) and 0.0 <= f <= 1.0):
            return f"battery level {f} must be within 0..1"
    return ""


@dataclass(frozen=True)
class ScheduledFault:
    fault: AutopilotFault
    at_s: float  # simulation time, or seconds after the first take-off
    after_takeoff: bool
    spec: str

    def due(self, t_s: float, takeoff_s: float | None) -> bool:
        if self.after_takeoff:
            return takeoff_s is not None and t_s >= takeoff_s + self.at_s
        return t_s >= self.at_s


def parse_fault_spec(spec: str) -> ScheduledFault:
    """``KIND@WHEN[:ARG][/LINK]`` (see the module's doc); errors name the spec at fault."""
    where = f"--fault {spec!r}"
    name, at, rest = spec.partition("@")
    kind = KINDS.get(name.strip())
    if kind is None:
        raise ConfigError(f"{where}: unknown fault {name!r}; known: {', '.join(KINDS)}")
    if not at:
        raise ConfigError(f"{where}: expected KIND@WHEN, e.g. takeover@air+10")
    rest, _, link = rest.partition("/")
    when, _, arg = rest.partition(":")
    when = when.strip()
    after_takeoff = when.startswith("air+")
    try:
        at_s = float(when[4:] if after_takeoff else when)
    except ValueError:
        raise ConfigError(f"{where}: WHEN {when!r} is not seconds or air+seconds") from None
    if not (math.isfinite(at_s) and at_s >= 0):
        raise ConfigError(f"{where}: WHEN must be >= 0 s")
    fault = AutopilotFault(kind=kind, link=link.strip())
    if link and kind != AutopilotFault.LINK_LOSS:
        raise ConfigError(f"{where}: only link_loss takes a /LINK")
    if arg:
        try:
            value = float(arg)
        except ValueError:
            raise ConfigError(f"{where}: {arg!r} is not a number") from None
        if kind == AutopilotFault.LOW_BATTERY:
            fault.battery_remaining_frac = value
        elif kind in (AutopilotFault.PILOT_TAKEOVER, AutopilotFault.CLEAR):
            raise ConfigError(f"{where}: {name} takes no argument")
        else:
            fault.duration_s = value
    elif kind == AutopilotFault.LOW_BATTERY:
        fault.battery_remaining_frac = DEFAULT_LOW_BATTERY_FRAC
    why = validate(fault)
    if why:
        raise ConfigError(f"{where}: {why}")
    return ScheduledFault(fault, at_s, after_takeoff, spec)


class FaultSchedule:
    """Faults waiting for their time; ``due`` hands each out once."""

    def __init__(self, faults: list[ScheduledFault]) -> None:
        self._waiting = list(faults)

    def due(self, t_s: float, takeoff_s: float | None) -> list[ScheduledFault]:
        ready = [f for f in self._waiting if f.due(t_s, takeoff_s)]
        self._waiting = [f for f in self._waiting if f not in ready]
        return ready

    def __len__(self) -> int:
        return len(self._waiting)
