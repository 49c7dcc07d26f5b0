"""When a HIL flight ends, and how far it got. Pure: poses and times in, a verdict out.

A flight ends at the route's end, on a deviation (lateral offset beyond half the road
width, or a collision with an obstacle), when it stalls or on a time limit. It stalls
when it has not got ``STALL_PROGRESS_M`` further along the route for ``stall_s``: DroNet's
command law stops for an obstacle in its path and never goes round it (and a pilot may
hover for other reasons), so such a flight would otherwise hover to the time limit, at
the price of minutes of simulation, and end with a reason that does not say why.

Its distance is the progress along the route from where the drone started to where it
ended (the paper's flight distance); checks begin once the drone is airborne, so
take-off on the start line never counts as a deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from a3d import msgs
from a3d.clock import ns_to_s
from sim.world.route import FlightEnd, Route

AIRBORNE_ALTITUDE_M = 1.0
# Progress along the route that counts as moving on. A drone that creeps past an
# obstacle at a few cm/s still makes it within the window; one that hovers does not.
STALL_PROGRESS_M = 1.0
STALL_S = 60.0


@dataclass
class FlightMonitor:
    route: Route
    start_s_m: float = 0.0
    time_limit_s: float = math.inf
    stall_s: float = STALL_S
    airborne: bool = False
    s_m: float = 0.0
    lateral_m: float = 0.0
    end: FlightEnd = FlightEnd.NONE
    reason: str = ""
    end_ns: int = 0
    first_ns: int = 0
    airborne_ns: int = 0
    poses: int = 0
    path_m: float = 0.0
    _last_ne: tuple[float, float] | None = field(default=None, repr=False)
    # Where the drone last got STALL_PROGRESS_M further along the route, and when.
    _progress_s_m: float = field(default=-math.inf, repr=False)
    _progress_ns: int = field(default=0, repr=False)

    @property
    def ended(self) -> bool:
        return self.end is not FlightEnd.NONE or bool(self.reason)

    @property
    def distance_m(self) -> float:
        return max(0.0, self.s_m - self.start_s_m)

    @property
    def completed(self) -> bool:
        return self.end is FlightEnd.FINISHED

    @property
    def duration_s(self) -> float:
        """From take-off to the end (0 for a flight that never took off or has not ended).
        ``airborne`` says whether it took off: a virtual clock's take-off may be at 0 ns."""
        if not (self.airborne and self.ended):
            return 0.0
        return ns_to_s(self.end_ns - self.airborne_ns)

    def on_pose(self, state: msgs.VehicleState, t_ns: int) -> bool:
        """Take one ``/sim/vehicle_pose``; True when the flight has just ended."""
        if self.ended:
            return False
        p = state.position_ned_m
        if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
            return False
        self.poses += 1
        if self.first_ns == 0:
            self.first_ns = t_ns
        altitude = -p.z
        if self._last_ne is not None and self.airborne:
            self.path_m += math.hypot(p.x - self._last_ne[0], p.y - self._last_ne[1])
        self._last_ne = (p.x, p.y)
        if not self.airborne and altitude >= AIRBORNE_ALTITUDE_M:
            self.airborne = True
            self.airborne_ns = t_ns
        check = self.route.check(p.x, p.y, altitude, s_hint_m=self.s_m or self.start_s_m)
        self.s_m, self.lateral_m = check.projection.s_m, check.projection.lateral_m
        if self.airborne and self.s_m >= self._progress_s_m + STALL_PROGRESS_M:
            self._progress_s_m, self._progress_ns = self.s_m, t_ns
        if self.airborne and check.end is not FlightEnd.NONE:
            self.end, self.end_ns = check.end, t_ns
            what = {
                FlightEnd.FINISHED: "reached the end of the route",
                FlightEnd.OFF_ROAD: f"left the road ({self.lateral_m:+.1f} m off the centre "
                f"line, half width {self.route.half_width_m:g} m)",
                FlightEnd.COLLISION: f"hit {check.obstacle.kind if check.obstacle else 'an'}"
                " obstacle",
            }
            self.reason = f"{what[check.end]} at s = {self.s_m:.1f} m"
            return True
        if self.airborne and ns_to_s(t_ns - self._progress_ns) > self.stall_s:
            self.reason = (
                f"stalled at s = {self.s_m:.1f} m (less than {STALL_PROGRESS_M:g} m "
                f"further along the route in {self.stall_s:g} s)"
            )
            self.end_ns = t_ns
            return True
        return self.on_time(t_ns)

    def on_time(self, t_ns: int) -> bool:
        """The time limit, checked also when no pose comes (a dead autopilot sends none)."""
        if self.ended or not self.airborne:
            return False
        if ns_to_s(t_ns - self.airborne_ns) > self.time_limit_s:
            self.reason = f"time limit of {self.time_limit_s:g} s after take-off"
            self.end_ns = t_ns
            return True
        return False

    def stop(self, reason: str, t_ns: int) -> None:
        """End the flight for a reason from outside (a crash, Ctrl-C, a pilot takeover)."""
        if not self.ended:
            self.reason, self.end_ns = reason, t_ns

    @property
    def outcome(self) -> str:
        if self.end is not FlightEnd.NONE:
            return self.end.value
        if self.reason.startswith("stalled"):
            return "stalled"
        return "time_limit" if self.reason.startswith("time limit") else "stopped"
