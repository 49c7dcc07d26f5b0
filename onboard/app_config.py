"""The onboard app's settings (``a3d onboard fly``'s options)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from a3d.scheduler.actions import Action
from a3d.scheduler.latency import DEFAULT_EDGE_PROFILE
from a3d.timing import TAU_S


@dataclass(frozen=True)
class OnboardConfig:
    drone_id: str = "drone1"
    connect_url: str = "udpin://0.0.0.0:14540"
    camera: str = "opencv:0"
    edge_endpoint: str | None = None  # None: no edge, everything runs on board
    edge_pub_endpoint: str | None = None
    edge_server_key: Path | None = None
    client_secret: Path | None = None
    policy: str = "a3d"  # the trained DRL scheduler (a3d/scheduler/data/a3d.npz)
    fixed_action: Action | None = None
    tau_s: float = TAU_S
    v_max_m_s: float = 3.0
    altitude_m: float = 2.5
    yaw_gain_per_s: float = 1.0
    device_profile: str | None = None  # onboard profile to pad local inference to
    edge_profile: str = DEFAULT_EDGE_PROFILE  # the edge's latencies, for Dynamic's rule
    engine: str = "fastest"
    weights: Path | None = None  # a weight set folder; None: the shipped model
    threads: int = 1
    offload_deadline_s: float | None = None
    log_path: Path = Path("logs/flight.mcap")
    log_frames: str = "png"  # png (lossless: exact replay), jpeg, none
    record: tuple[tuple[str, str], ...] = ()  # (topic, endpoint): more topics for the log
    attachments: tuple[Path, ...] = ()
    metadata: tuple[tuple[str, str], ...] = ()
    max_flight_s: float | None = None
    camera_timeout_s: float = 2.0
    on_exit: str = "land"  # land | hold
    interface: str | None = None  # network interface whose counters to log
    bring_up: bool = True  # False: the vehicle is already flying in offboard (tests)
    edge_warmup_s: float = 20.0  # before take-off: how long the first offload may take
