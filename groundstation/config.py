"""The edge server's settings, one dataclass, checked once at start-up."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from a3d.errors import ConfigError
from a3d.timing import TAU_S
from groundstation.allocator import AllocatorKind
from groundstation.defaults import (
    DEFAULT_BIND,
    DEFAULT_LOWER_BOUND_CORES,
    DEFAULT_PUB_BIND,
    DEFAULT_STEP_CORES,
    DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S,
    DEFAULT_UPPER_BOUND_CORES,
)
from groundstation.protocol import DRONE_ID_RE, Limits

ENGINE_NAMES: tuple[str, ...] = ("fastest", "onnx", "torchscript")  # a3d.nav.engines


def host_cores() -> float:
    """The CPUs this process may run on (its affinity mask, as a container would see)."""
    try:
        return float(len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return float(os.cpu_count() or 1)


@dataclass(frozen=True)
class EdgeServerConfig:
    bind: str = DEFAULT_BIND
    pub_bind: str = DEFAULT_PUB_BIND
    # Security: CURVE unless insecure.
    insecure: bool = False
    server_key: Path | None = None  # the server's .key_secret
    allow_keys: Path | None = None  # directory of drones' public .key files
    allowed_drones: frozenset[str] | None = None  # insecure allowlist (None: any)
    max_drones: int = 32
    # Allocation.
    allocator: AllocatorKind = AllocatorKind.A3D
    total_cores: float | None = None  # lambda; None: this machine's cores
    upper_bound: float = DEFAULT_UPPER_BOUND_CORES
    lower_bound: float = DEFAULT_LOWER_BOUND_CORES
    step_cores: float = DEFAULT_STEP_CORES
    tau_s: float = TAU_S
    regression: Path | None = None  # None: the shipped fit
    unknown_bandwidth_mbit_s: float = DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S
    # Serving containers.
    containers: str = "auto"  # auto, cgroup, threads
    engine: str = "fastest"
    device_profile: str | None = None
    idle_timeout_s: float = 30.0
    start_timeout_s: float = 60.0
    job_timeout_s: float = 10.0
    # Robustness.
    limits: Limits = field(default_factory=Limits)
    max_rate_hz: float = 100.0
    burst: int = 20
    # Life cycle and observability.
    shutdown_timeout_s: float = 2.0
    stats_interval_s: float = 10.0
    ready_file: Path | None = None
    stats_json: Path | None = None

    def lambda_cores(self) -> float:
        return host_cores() if self.total_cores is None else self.total_cores

    def validate(self) -> None:
        def positive(name: str, v: float) -> None:
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"--{name.replace('_', '-')} must be > 0, got {v}")

        for name in (
            "tau_s",
            "idle_timeout_s",
            "start_timeout_s",
            "job_timeout_s",
            "max_rate_hz",
            "shutdown_timeout_s",
            "stats_interval_s",
            "step_cores",
            "upper_bound",
            "lower_bound",
            "unknown_bandwidth_mbit_s",
        ):
            positive(name, float(getattr(self, name)))
        if self.total_cores is not None:
            positive("cores", self.total_cores)
        if self.lower_bound > self.upper_bound:
            raise ConfigError(
                f"--lower-bound {self.lower_bound} > --upper-bound {self.upper_bound}"
            )
        if self.engine not in ENGINE_NAMES:
            raise ConfigError(f"--engine {self.engine!r}: use one of {', '.join(ENGINE_NAMES)}")
        if self.containers not in ("auto", "cgroup", "threads"):
            raise ConfigError(f"--containers {self.containers!r}: use auto, cgroup or threads")
        if self.burst < 1 or self.max_drones < 1:
            raise ConfigError("--burst and --max-drones must be at least 1")
        if self.limits.max_jpeg_bytes < 1024:
            raise ConfigError(f"--max-jpeg-bytes {self.limits.max_jpeg_bytes} < 1024")
        if self.insecure:
            if self.server_key or self.allow_keys:
                raise ConfigError("--insecure takes no --server-key / --allow-keys")
        else:
            if self.server_key is None or self.allow_keys is None:
                raise ConfigError(
                    "CURVE needs --server-key (the edge's .key_secret) and --allow-keys (a "
                    "directory of drones' public .key files; make them with `a3d keys gen`); "
                    "pass --insecure for plain TCP"
                )
            if self.allowed_drones is not None:
                raise ConfigError(
                    "--allow-drone is for --insecure; with CURVE the allowlist is --allow-keys"
                )
        for d in self.allowed_drones or ():
            if not DRONE_ID_RE.fullmatch(d):
                raise ConfigError(f"--allow-drone {d!r}: ids are 1-64 of [A-Za-z0-9_.-]")
