"""What a HIL flight is asked to do (the options of ``a3d hil run``), and its summary."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from hil.link.trace_spec import DEFAULT_TRACE

# Drones after the first get the other synthetic held-out levels, as the paper's four
# drones flew the traces B1..B4.
MULTI_DRONE_TRACES = (
    "synthetic:synth_b1_0",
    "synthetic:synth_b2_0",
    "synthetic:synth_b3_0",
    "synthetic:synth_b4_0",
)
START_SPACING_M = 12.0  # drones start this far apart along the route
FORCED_LATENCY_ACTION = "448/onboard"
# What --kill may name: the edge (shared), or one drone's part as dN-PART (PART alone is
# the first drone's).
DRONE_PARTS: tuple[str, ...] = ("link", "camera", "autopilot", "onboard")


def kill_target(part: str, drones: int) -> tuple[int | None, str]:
    """(drone index or None for the edge, part kind) of a --kill name; ConfigError if none."""
    if part == "edge":
        return None, "edge"
    name = part if "-" in part else f"d0-{part}"
    drone, _, kind = name.partition("-")
    index = drone[1:]
    if not (drone.startswith("d") and index.isdigit() and int(index) < drones):
        raise ConfigError(f"--kill {part}: no drone {drone!r} (this flight has d0..d{drones - 1})")
    if kind not in DRONE_PARTS:
        raise ConfigError(
            f"--kill {part}: no part {kind!r}; parts: edge, {', '.join(DRONE_PARTS)} "
            "(dN-PART for drone N)"
        )
    return int(index), kind


@dataclass(frozen=True)
class FlightSpec:
    route: str = "campus"
    policy: str = "a3d"
    action: str | None = None  # for policy "fixed"
    traces: tuple[str, ...] = (DEFAULT_TRACE,)
    v_max_m_s: float = 3.0
    yaw_gain_per_s: float = 1.0
    altitude_m: float = 2.5
    device_profile: str = "up_core"
    edge_profile: str = "paper_workstation"
    edge_cores: float = 4.0
    allocator: str = "a3d"
    seed: int = 0
    log: Path | None = None
    drones: int = 1
    clock: str = "real"  # real | virtual
    netem: bool = False
    time_limit_s: float | None = None  # default: from the route length and v_max
    delay_ms: float = 10.0
    appearance: str = "default"
    # Fault injection: (part, seconds after take-off) to SIGKILL, e.g. ("edge", 6.0),
    # ("camera", 6.0) for the first drone's camera, ("d1-link", 8.0).
    kills: tuple[tuple[str, float], ...] = ()
    insecure: bool = False
    extra_onboard_args: tuple[str, ...] = ()
    # Every decision at 448 px on board, applied exactly this long after its capture (the
    # paper's Fig. 3 / 13a): sets policy, action and onboard profile accordingly.
    forced_latency_s: float | None = None
    # The navigation model's weight set (a folder with manifest.json); None: the shipped one.
    weights: str | None = None
    # Camera frames in the log: png (exact replay), jpeg, none; None: png in real time,
    # none in virtual time (rendering them again is what costs; replay needs them).
    log_frames: str | None = None

    def __post_init__(self) -> None:
        if self.forced_latency_s is not None:
            L = self.forced_latency_s
            if not (math.isfinite(L) and 0 < L <= 10):
                raise ConfigError(f"--forced-latency-s must be within (0, 10] s, got {L}")
            object.__setattr__(self, "policy", "fixed")
            object.__setattr__(self, "action", FORCED_LATENCY_ACTION)
            object.__setattr__(self, "device_profile", f"const:{L:g}")
        if self.drones < 1 or self.drones > 15:
            raise ConfigError(f"--drones must be 1..15, got {self.drones}")
        if not 0 < self.v_max_m_s <= 10:
            raise ConfigError(f"--v-max must be within (0, 10] m/s, got {self.v_max_m_s}")
        if self.clock not in ("real", "virtual"):
            raise ConfigError(f"--clock must be real or virtual, got {self.clock!r}")
        if not self.edge_cores > 0:
            raise ConfigError(f"--edge-cores must be > 0, got {self.edge_cores}")
        if not self.traces:
            raise ConfigError("at least one trace")
        for part, after_s in self.kills:
            kill_target(part, self.drones)
            if not (math.isfinite(after_s) and after_s >= 0):
                raise ConfigError(f"--kill {part}@{after_s}: the time must be >= 0 s")
        if self.log_frames not in (None, "png", "jpeg", "none"):
            raise ConfigError(f"--log-frames must be png, jpeg or none, not {self.log_frames!r}")

    def trace_for(self, drone: int) -> tuple[str, float]:
        """(trace spec, start offset in s) of drone ``drone``."""
        if drone < len(self.traces):
            return self.traces[drone], 0.0
        if self.traces == (DEFAULT_TRACE,):
            return MULTI_DRONE_TRACES[drone % len(MULTI_DRONE_TRACES)], 30.0 * (drone // 4)
        return self.traces[drone % len(self.traces)], 37.0 * drone

    def time_limit(self, route_length_m: float) -> float:
        if self.time_limit_s is not None:
            return self.time_limit_s
        # Three times the time at full speed, plus take-off: generous, but a hovering or
        # circling drone still ends.
        return 3.0 * route_length_m / self.v_max_m_s + 60.0

    def log_path(self) -> Path:
        if self.log is not None:
            return self.log
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        return Path("logs") / f"{stamp}-{self.route}-{self.policy}.mcap"


@dataclass
class DroneSummary:
    drone_id: str
    route: str
    policy: str
    trace: str
    completed: bool
    outcome: str
    end_reason: str
    distance_m: float
    duration_s: float
    decisions: int
    qon: float
    latency_ms_p50: float
    latency_ms_p95: float
    offload_ratio: float
    fallbacks: int
    log_path: str
    exit_code: int = 0  # the onboard app's (non-zero: it ended on a fault)


@dataclass
class FlightSummary:
    route: str
    policy: str
    clock: str
    completed: bool
    distance_m: float
    duration_s: float
    decisions: int
    qon: float
    latency_ms_p50: float
    latency_ms_p95: float
    offload_ratio: float
    log_path: str
    end_reason: str = ""
    drones: list[DroneSummary] = field(default_factory=list)
    spec: dict[str, Any] = field(default_factory=dict)
    # non-zero: a part crashed or a drone's flight ended on a fault (`a3d hil run`'s exit)
    exit_code: int = 0

    @staticmethod
    def of(spec: FlightSpec, drones: list[DroneSummary]) -> FlightSummary:
        def mean(xs: list[float]) -> float:
            vals = [x for x in xs if math.isfinite(x)]
            return sum(vals) / len(vals) if vals else math.nan

        return FlightSummary(
            route=spec.route,
            policy=spec.policy,
            clock=spec.clock,
            completed=all(d.completed for d in drones),
            distance_m=mean([d.distance_m for d in drones]),
            duration_s=mean([d.duration_s for d in drones]),
            decisions=sum(d.decisions for d in drones),
            qon=mean([d.qon for d in drones]),
            latency_ms_p50=mean([d.latency_ms_p50 for d in drones]),
            latency_ms_p95=mean([d.latency_ms_p95 for d in drones]),
            offload_ratio=mean([d.offload_ratio for d in drones]),
            log_path=drones[0].log_path
            if len(drones) == 1
            else str(Path(drones[0].log_path).parent),
            end_reason="; ".join(
                (f"{d.drone_id}: " if len(drones) > 1 else "") + d.end_reason for d in drones
            ),
            drones=drones if len(drones) > 1 else [],
            spec={k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(spec).items()},
            exit_code=1 if any(d.exit_code for d in drones) else 0,
        )

    def to_json(self) -> str:
        def clean(x: Any) -> Any:
            if isinstance(x, float) and not math.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list | tuple):
                return [clean(v) for v in x]
            return x

        return json.dumps(clean(asdict(self)), indent=2)

    def text(self) -> str:
        lines = [
            f"route {self.route}, policy {self.policy}, clock {self.clock}: "
            + ("completed" if self.completed else "did not complete"),
            f"  distance {self.distance_m:.1f} m in {self.duration_s:.1f} s, "
            f"{self.decisions} decisions, QoN {self.qon:.3f}",
            f"  end-to-end latency p50 {self.latency_ms_p50:.0f} ms, p95 "
            f"{self.latency_ms_p95:.0f} ms, offload ratio {self.offload_ratio:.2f}",
        ]
        for d in self.drones:
            lines.append(
                f"  {d.drone_id}: {d.outcome} ({d.end_reason}), {d.distance_m:.1f} m, "
                f"QoN {d.qon:.3f}, p50 {d.latency_ms_p50:.0f} ms, offload {d.offload_ratio:.2f},"
                f" trace {d.trace}"
            )
        if not self.drones:
            lines.append(f"  ended: {self.end_reason}")
            lines.append(f"  log: {self.log_path}")
        return "\n".join(lines)
