"""A LiPo pack drained by flight: remaining charge, voltage and current, pure.

Power is modelled as hover power plus a term growing with the square of the speed
(induced and parasitic drag), so a full pack lasts ``hover_endurance_s`` in a hover and
less in fast flight; armed on the ground the motors idle at a tenth of hover power.
Voltage follows the charge along a typical LiPo discharge curve (4.2 V a cell full,
3.5 V empty) less a sag proportional to the current. The warning levels are PX4's:
BAT_LOW_THR, BAT_CRIT_THR and BAT_EMERGEN_THR on the remaining fraction.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class BatteryWarning(IntEnum):
    """MAV_BATTERY_CHARGE_STATE's warning levels, in order of severity."""

    OK = 1
    LOW = 2
    CRITICAL = 3
    EMERGENCY = 4


@dataclass(frozen=True)
class BatteryConfig:
    cells: int = 4
    capacity_mah: float = 3000.0
    hover_endurance_s: float = 900.0
    speed_power_coeff: float = 0.01  # extra power fraction per (m/s)^2
    idle_power_frac: float = 0.1
    internal_resistance_ohm: float = 0.03


@dataclass
class Battery:
    config: BatteryConfig
    remaining_frac: float = 1.0
    current_a: float = 0.0
    consumed_mah: float = 0.0

    def hover_current_a(self) -> float:
        return self.config.capacity_mah / 1000.0 * 3600.0 / self.config.hover_endurance_s

    def drain(self, dt_s: float, *, armed: bool, in_air: bool, speed_m_s: float) -> None:
        """Discharge for ``dt_s`` of flight in the given state."""
        if not armed:
            self.current_a = 0.0
            return
        power = (1.0 + self.config.speed_power_coeff * speed_m_s**2) if in_air else 0.0
        power = max(power, self.config.idle_power_frac)
        self.current_a = self.hover_current_a() * power
        used_mah = self.current_a * dt_s / 3.6
        self.consumed_mah += used_mah
        self.remaining_frac = max(0.0, self.remaining_frac - used_mah / self.config.capacity_mah)

    def set_remaining(self, frac: float) -> None:
        self.remaining_frac = min(1.0, max(0.0, frac))

    def voltage_v(self) -> float:
        r = self.remaining_frac
        # Steep at both ends, flat in the middle, as LiPo cells are.
        cell = 3.5 + 0.7 * (0.1 * r + 0.8 * r**0.5 * (1 - (1 - r) ** 6) + 0.1 * r**3)
        cell = min(4.2, cell)
        return self.config.cells * cell - self.current_a * self.config.internal_resistance_ohm

    def cell_voltages_mv(self) -> list[int]:
        per_cell = self.voltage_v() / self.config.cells
        return [round(per_cell * 1000.0)] * self.config.cells

    def warning(self, low: float, critical: float, emergency: float) -> BatteryWarning:
        r = self.remaining_frac
        if r <= emergency:
            return BatteryWarning.EMERGENCY
        if r <= critical:
            return BatteryWarning.CRITICAL
        if r <= low:
            return BatteryWarning.LOW
        return BatteryWarning.OK
