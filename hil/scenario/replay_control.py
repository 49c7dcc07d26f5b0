"""Replay of the flight controller: the logged decisions through the offboard supervisor
(the command law the log names, the stale-decision hover), compared with the logged setpoints.

Inputs from the log, in time order: every ``/nav/decision`` (submitted when it was
ready, as the app submits it) and, at each ``/control/setpoint``, the altitude the law
held with (``altitude_m``). Output: the setpoint the supervisor gives at that moment, field
by field against the logged one. The law's settings come from the log's metadata
(``command_law``, ``v_max_m_s``, ``yaw_gain_per_s``, ``altitude_m``; a log from before the
``command_law`` key flew DroNet's law) unless the caller overrides them, so a changed
command law shows as setpoints that differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from a3d import msgs
from a3d.errors import ConfigError
from onboard.core.command_law import COMMAND_LAWS, LEGACY_COMMAND_LAW, CommandLawConfig, Decision
from onboard.core.flight_config import FlightConfig
from onboard.core.supervisor import OffboardSupervisor

SETPOINT_TOL = 1e-6  # m/s and rad/s: the same law on the same inputs, float noise only
# A keeper tick may fall between a decision becoming ready and its submission (the same
# loop iteration, microseconds apart): such a tick still flies on the older decision.
SUBMIT_RACE_NS = 2_000_000
_FIELDS = ("forward_m_s", "right_m_s", "down_m_s", "yaw_rate_rad_s")


@dataclass
class ControlReplay:
    setpoints: int = 0
    setpoint_max_diff: float = 0.0  # the largest difference, in the field's unit
    mismatches: list[str] = field(default_factory=list)


def law_from_metadata(
    meta: dict[str, str], law: str | None = None, **override: float
) -> tuple[CommandLawConfig, float]:
    """The command law a flight flew with (and its target altitude), from its metadata:
    the law the log names (``command_law``; a log from before the key is DroNet's), or
    ``law`` instead."""

    def num(key: str, default: float) -> float:
        if key in override:
            return override[key]
        try:
            return float(meta.get(key, default))
        except ValueError:
            return default

    name = law or meta.get("command_law") or LEGACY_COMMAND_LAW
    if name not in COMMAND_LAWS:
        raise ConfigError(
            f"the log names command law {name!r}, which this a3d does not know "
            f"({', '.join(COMMAND_LAWS)}): replay it with --command-law"
        )
    cfg = CommandLawConfig(
        law=name, v_max_m_s=num("v_max_m_s", 3.0), yaw_gain_per_s=num("yaw_gain_per_s", 1.0)
    )
    return cfg, num("altitude_m", 2.5)


def replay_control(
    decisions: list[msgs.NavDecision],
    setpoints: list[msgs.VelocitySetpoint],
    law: CommandLawConfig,
    target_altitude_m: float,
) -> ControlReplay:
    out = ControlReplay()
    if not setpoints:
        return out
    sup = OffboardSupervisor(FlightConfig(law=law, stall_action_after_s=1e6))
    sup.start(setpoints[0].timestamp_ns, target_altitude_m)
    queue = sorted(decisions, key=lambda d: (d.ready_time_ns, d.capture_time_ns))
    i = 0
    for sp in setpoints:
        t = sp.timestamp_ns
        while i < len(queue) and queue[i].ready_time_ns <= t:
            d = queue[i]
            racing = (
                t - d.ready_time_ns < SUBMIT_RACE_NS
                and sp.decision_capture_time_ns != d.capture_time_ns
            )
            if racing:
                break
            sup.submit(
                Decision(d.steering_rad, d.collision_prob, d.capture_time_ns, d.ready_time_ns),
                d.ready_time_ns,
            )
            i += 1
        alt = sp.altitude_m if math.isfinite(sp.altitude_m) and sp.altitude_m != 0.0 else None
        again = sup.setpoint(t, alt)
        out.setpoints += 1
        diff = max(abs(getattr(again, f) - getattr(sp, f)) for f in _FIELDS)
        if alt is None:  # an old log without the law's altitude: the hold is not comparable
            diff = max(abs(getattr(again, f) - getattr(sp, f)) for f in _FIELDS if f != "down_m_s")
        out.setpoint_max_diff = max(out.setpoint_max_diff, diff)
        same_decision = again.decision_capture_time_ns == sp.decision_capture_time_ns
        if diff > SETPOINT_TOL or not same_decision or again.hover != sp.hover:
            out.mismatches.append(
                f"setpoint at {t / 1e9:.3f} s: forward {sp.forward_m_s:.4f} -> "
                f"{again.forward_m_s:.4f} m/s, yaw rate {sp.yaw_rate_rad_s:+.4f} -> "
                f"{again.yaw_rate_rad_s:+.4f} rad/s"
                + ("" if same_decision else ", on another decision")
            )
    return out
