"""What a HIL flight is asked to do (the options of ``a3d hil run``), and its summary."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.options.settings import check_fields, option
from a3d.options.types import (
    CORES,
    NON_NEGATIVE_S,
    POSITIVE_S,
    SEED,
    count,
    input_dir,
    name_or_text_file,
    output_path,
    parsed_by,
    seconds,
)
from a3d.scheduler.actions import Action
from a3d.scheduler.policies import POLICY_NAMES
from groundstation.defaults import ALLOCATOR_NAMES
from onboard.config import (
    ALTITUDE,
    DEFAULT_ALTITUDE_M,
    DEFAULT_V_MAX_M_S,
    DEFAULT_YAW_GAIN_PER_S,
    LINK_DELAY_MS,
    V_MAX,
    YAW_GAIN,
)
from onboard.core.camera_faults import CAMERA_TIMEOUT_S
from sim.geometric_pilot import MODEL, PilotSpec
from sim.traces.spec import DEFAULT_TRACE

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


ROUTE_FILE = name_or_text_file("route file")
ONBOARD_PROFILE = name_or_text_file("onboard profile")
EDGE_PROFILE = name_or_text_file("edge profile")
ACTION = parsed_by(Action.parse, "action")
MAX_DRONES = 15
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


def kill_spec(text: str) -> tuple[str, float]:
    """``PART@SECONDS``: a part of the flight to SIGKILL that long after take-off (the
    part is checked against the flight's drones by :func:`kill_target` in the spec)."""
    part, sep, after = text.partition("@")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected PART@SECONDS, got {text!r}")
    try:
        kill_target(part.strip(), MAX_DRONES)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(f"expected PART@SECONDS: {exc}") from None
    return part.strip(), float(NON_NEGATIVE_S(after))


def _kill_tuple(items: list[tuple[str, float]]) -> tuple[tuple[str, float], ...]:
    return tuple((p, float(t)) for p, t in items)


def _kill_texts(kills: Any) -> list[str]:
    """``--kill`` texts of a kills field (tuples, or a JSON summary's lists)."""
    return [f"{part}@{after}" for part, after in kills]


SCHEDULING, EDGE_LINK, RUN, FAULTS = (
    "scheduler and model",
    "edge and link",
    "run",
    "fault injection",
)


@dataclass(frozen=True)
class FlightSpec:
    """A HIL flight's settings; each field marked :func:`option` is an option of
    ``a3d hil run`` (and a key of its ``--config`` file)."""

    route: str = field(
        default="campus", metadata=option("shipped route name or route file", type=ROUTE_FILE)
    )
    policy: str = field(
        default="a3d",
        metadata=option("scheduler policy", choices=POLICY_NAMES, group=SCHEDULING),
    )
    action: str | None = field(
        default=None,
        metadata=option(
            "the action of --policy fixed, e.g. 224/edge-q60 or 448/onboard",
            type=ACTION,
            group=SCHEDULING,
        ),
    )
    traces: tuple[str, ...] = field(
        default=(DEFAULT_TRACE,),
        metadata=option(
            "bandwidth trace (file, synthetic:NAME|SEED[xSCALE], const:MBIT); repeat for "
            "several drones (more drones than traces get the held-out levels B1..B4)",
            flag="--trace",
            repeat=True,
            type=name_or_text_file("trace file"),
            to_field=tuple,
            group=EDGE_LINK,
        ),
    )
    v_max_m_s: float = field(default=DEFAULT_V_MAX_M_S, metadata=V_MAX)
    yaw_gain_per_s: float = field(default=DEFAULT_YAW_GAIN_PER_S, metadata=YAW_GAIN)
    altitude_m: float = field(default=DEFAULT_ALTITUDE_M, metadata=ALTITUDE)
    device_profile: str = field(
        default="up_core",
        metadata=option(
            "onboard device profile (name or .json) the drone's computer is padded to",
            flag="--onboard-profile",
            aliases=("--device-profile",),
            type=ONBOARD_PROFILE,
            group=SCHEDULING,
        ),
    )
    edge_profile: str = field(
        default="paper_workstation",
        metadata=option(
            "edge device profile (name or .json) the edge's inference is padded to",
            type=EDGE_PROFILE,
            group=EDGE_LINK,
        ),
    )
    edge_cores: float = field(
        default=4.0,
        metadata=option(
            "lambda: the cores the edge's allocator divides among the drones",
            type=CORES,
            group=EDGE_LINK,
        ),
    )
    allocator: str = field(
        default="a3d",
        metadata=option("the edge's allocator", choices=ALLOCATOR_NAMES, group=EDGE_LINK),
    )
    seed: int = field(
        default=0, metadata=option("seed of the world, the link and the noise", type=SEED)
    )
    log: Path | None = field(
        default=None,
        metadata=option(
            "flight log (default: logs/<date>-<time>-<route>-<policy>.mcap)",
            type=output_path("flight log"),
            group=RUN,
        ),
    )
    drones: int = field(
        default=1, metadata=option("drones flying at once", type=count(1, 15), group=RUN)
    )
    clock: str = field(
        default="real",
        metadata=option(
            "virtual: one process, latencies from the profiles and the trace, far faster "
            "than real time",
            choices=("real", "virtual"),
            group=RUN,
        ),
    )
    netem: bool = field(
        default=False,
        metadata=option(
            "shape the link in the kernel (network namespaces + tc; root only)", group=EDGE_LINK
        ),
    )
    time_limit_s: float | None = field(
        default=None,
        metadata=option(
            "seconds after take-off (default: 3x the route at v_max + 60)",
            aliases=("--time-limit",),
            type=POSITIVE_S,
            group=RUN,
        ),
    )
    delay_ms: float = field(
        default=10.0,
        metadata=option("one-way link delay", type=LINK_DELAY_MS, group=EDGE_LINK),
    )
    appearance: str = field(
        default="default",
        metadata=option(
            "the camera's look: a clear day, no haze/noise at all, or random from --seed",
            choices=("default", "plain", "random"),
        ),
    )
    # Fault injection: (part, seconds after take-off) to SIGKILL, e.g. ("edge", 6.0),
    # ("camera", 6.0) for the first drone's camera, ("d1-link", 8.0).
    kills: tuple[tuple[str, float], ...] = field(
        default=(),
        metadata=option(
            "SIGKILL a part S seconds after take-off: edge, camera, link, autopilot, "
            "onboard (the first drone's) or dN-camera ...; repeatable",
            flag="--kill",
            repeat=True,
            type=kill_spec,
            metavar="PART@S",
            to_field=_kill_tuple,
            from_field=_kill_texts,
            group=FAULTS,
        ),
    )
    insecure: bool = field(
        default=False,
        metadata=option("plain TCP to the edge (no CURVE)", group=EDGE_LINK),
    )
    extra_onboard_args: tuple[str, ...] = ()
    # The onboard app's --camera-timeout-s (set in code, not an option of `a3d hil run`):
    # the virtual flight's decision step uses it, the real-time runner passes it on.
    camera_timeout_s: float = CAMERA_TIMEOUT_S
    # Every decision at 448 px on board, applied exactly this long after its capture (the
    # paper's Fig. 3 / 13a): sets policy, action and onboard profile accordingly.
    forced_latency_s: float | None = field(
        default=None,
        metadata=option(
            "every decision at 448 px on board, applied this long after its capture "
            "(sets --policy fixed --action 448/onboard --onboard-profile const:L)",
            type=seconds(hi=10.0),
            group=SCHEDULING,
        ),
    )
    # The navigation model's weight set (a folder with manifest.json); None: the shipped one.
    weights: str | None = field(
        default=None,
        metadata=option(
            "the navigation model's weight set, a folder with manifest.json "
            "(default: the shipped model)",
            type=input_dir("weight set"),
            to_field=str,
            group=SCHEDULING,
        ),
    )

    # Who decides: the model, or the geometric pilot (the frame pose's labels; virtual
    # time only, where the pose is known): what the route and the latency allow.
    pilot: str = field(
        default=MODEL,
        metadata=option(
            "who decides: the navigation model, or label (label:K): the steering label "
            "(times K) and collision label of each frame's pose, a perfect perceiver "
            "(virtual clock only); label:K,bias=B,noise=S adds a model's error (rad, noise "
            "drawn from --seed; corr=L correlates it over L m of road), near=N,far=F "
            "move the label's look-ahead points (m)",
            type=parsed_by(PilotSpec.parse, "pilot"),
            group=SCHEDULING,
        ),
    )

    # Camera frames in the log: png (exact replay), jpeg, none; None: png in real time,
    # none in virtual time (rendering them again is what costs; replay needs them).
    log_frames: str | None = field(
        default=None,
        metadata=option(
            "how camera frames are logged: png (exact replay), jpeg or none (default: png in "
            "real time, none in virtual time)",
            choices=("png", "jpeg", "none"),
            group=RUN,
        ),
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.forced_latency_s is not None:
            L = self.forced_latency_s
            object.__setattr__(self, "policy", "fixed")
            object.__setattr__(self, "action", FORCED_LATENCY_ACTION)
            object.__setattr__(self, "device_profile", f"const:{L:g}")
        if self.policy == "fixed" and self.action is None:
            raise ConfigError("--policy fixed needs --action, e.g. --action 224/edge-q60")
        if not self.traces:
            raise ConfigError("at least one trace")
        if not PilotSpec.parse(self.pilot).is_model and self.clock != "virtual":
            raise ConfigError(
                f"--pilot {self.pilot}: only the simulator knows a frame's pose; "
                "use --clock virtual"
            )
        for part, after_s in self.kills:
            kill_target(part, self.drones)
            NON_NEGATIVE_S.require(after_s, f"--kill {part}@{after_s}")
        POSITIVE_S.require(self.camera_timeout_s, "camera_timeout_s")

    @property
    def onboard_profile(self) -> str:
        return self.device_profile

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
