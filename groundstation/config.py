"""The edge server's settings, one dataclass, checked once at start-up."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from a3d.engine_kinds import DEFAULT_ENGINE_KIND, ENGINE_KINDS
from a3d.errors import ConfigError
from a3d.options.settings import check_fields, option
from a3d.options.types import (
    BIND_ENDPOINT,
    CORES,
    COUNT,
    HERTZ,
    MBIT_S,
    POSITIVE_S,
    count,
    input_dir,
    input_file,
    name_or_text_file,
    non_empty,
    output_file,
    secret_file,
)
from a3d.timing import TAU_S
from groundstation.allocator import AllocatorKind
from groundstation.defaults import (
    ALLOCATOR_NAMES,
    DEFAULT_BIND,
    DEFAULT_LOWER_BOUND_CORES,
    DEFAULT_PUB_BIND,
    DEFAULT_STEP_CORES,
    DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S,
    DEFAULT_UPPER_BOUND_CORES,
)
from groundstation.protocol import DRONE_ID_RE, Limits

CONTAINER_KINDS: tuple[str, ...] = ("auto", "cgroup", "threads")


def host_cores() -> float:
    """The CPUs this process may run on (its affinity mask, as a container would see)."""
    try:
        return float(len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return float(os.cpu_count() or 1)


NET, ALLOC, CONTAINERS, ROBUST, LIFE = (
    "network and security",
    "resource allocation",
    "serving containers",
    "robustness",
    "life cycle and observability",
)
MAX_JPEG_BYTES = count(1024)


def _limits(max_jpeg_bytes: int) -> Limits:
    return Limits(max_jpeg_bytes=max_jpeg_bytes)


@dataclass(frozen=True)
class EdgeServerConfig:
    """The edge server's settings; each field marked :func:`option` is an option of
    ``a3d edge serve`` (and a key of its ``--config`` file). Checked by :meth:`validate`."""

    bind: str = field(
        default=DEFAULT_BIND,
        metadata=option("offload ROUTER endpoint", type=BIND_ENDPOINT, group=NET),
    )
    pub_bind: str = field(
        default=DEFAULT_PUB_BIND,
        metadata=option(
            "state-sync PUB endpoint: allocations and stats", type=BIND_ENDPOINT, group=NET
        ),
    )
    # Security: CURVE unless insecure.
    insecure: bool = field(
        default=False,
        metadata=option("plain TCP, no encryption or authentication", group=NET),
    )
    server_key: Path | None = field(
        default=None,
        metadata=option(
            "the edge's CURVE .key_secret file (or a pipe, /dev/fd/N)",
            type=secret_file("server key"),
            group=NET,
        ),
    )
    allow_keys: Path | None = field(
        default=None,
        metadata=option(
            "folder of the allowed drones' public .key files",
            type=input_dir("allowlist folder"),
            group=NET,
        ),
    )
    # The insecure allowlist (None: any id).
    allowed_drones: frozenset[str] | None = field(
        default=None,
        metadata=option(
            "with --insecure: a drone id to serve; repeatable (default: any id)",
            flag="--allow-drone",
            repeat=True,
            metavar="ID",
            to_field=frozenset,
            group=NET,
        ),
    )
    max_drones: int = field(
        default=32, metadata=option("drones served at once", type=COUNT, group=NET)
    )
    # Allocation.
    allocator: AllocatorKind = field(
        default=AllocatorKind.A3D,
        metadata=option(
            "a3d = Algorithm 1; even; agnostic (told lambda, split evenly); nobounds (Eq. 5 only)",
            choices=ALLOCATOR_NAMES,
            to_field=AllocatorKind,
            group=ALLOC,
        ),
    )
    # lambda; None: this machine's cores
    total_cores: float | None = field(
        default=None,
        metadata=option(
            "lambda, the cores the allocator divides (default: this machine's); more than "
            "the machine has scales the kernel quotas down in proportion (use with "
            "--edge-profile)",
            flag="--edge-cores",
            aliases=("--cores",),
            type=CORES,
            group=ALLOC,
        ),
    )
    upper_bound: float = field(
        default=DEFAULT_UPPER_BOUND_CORES,
        metadata=option("h, a drone's largest share [cores]", type=CORES, group=ALLOC),
    )
    lower_bound: float = field(
        default=DEFAULT_LOWER_BOUND_CORES,
        metadata=option("l, a drone's smallest share [cores]", type=CORES, group=ALLOC),
    )
    step_cores: float = field(
        default=DEFAULT_STEP_CORES,
        metadata=option(
            "share granularity in cores, as Docker --cpus", flag="--step", type=CORES, group=ALLOC
        ),
    )
    tau_s: float = field(
        default=TAU_S,
        metadata=option(
            "time between allocation rounds", aliases=("--tau",), type=POSITIVE_S, group=ALLOC
        ),
    )
    # None: the shipped fit
    regression: Path | None = field(
        default=None,
        metadata=option(
            "R(b) JSON from scripts/fit_offload_regression.py (default: the shipped fit)",
            type=input_file("regression file", text=True),
            group=ALLOC,
        ),
    )
    unknown_bandwidth_mbit_s: float = field(
        default=DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S,
        metadata=option(
            "Mbit/s assumed for a drone that reported none",
            flag="--unknown-bandwidth",
            type=MBIT_S,
            group=ALLOC,
        ),
    )
    # Serving containers.
    containers: str = field(
        default="auto",
        metadata=option(
            "cgroup: kernel CPU quotas (error if impossible); threads: thread limits only; "
            "auto: cgroup, else threads with a warning",
            choices=CONTAINER_KINDS,
            group=CONTAINERS,
        ),
    )
    engine: str = field(
        default=DEFAULT_ENGINE_KIND,
        metadata=option("inference engine of the workers", choices=ENGINE_KINDS, group=CONTAINERS),
    )
    weights: str | None = field(
        default=None,
        metadata=option(
            "the navigation model's weight set the workers serve, a folder with "
            "manifest.json (default: the shipped model); requests are taken at its "
            "resolutions",
            type=input_dir("weight set"),
            to_field=str,
            group=CONTAINERS,
        ),
    )
    # The edge profile to pad inference to.
    edge_profile: str | None = field(
        default=None,
        metadata=option(
            "edge device profile (name or .json): pad each inference up to its latency at "
            "the container's share (a desk standing in for the paper's workstation)",
            flag="--edge-profile",
            aliases=("--device-profile",),
            type=name_or_text_file("edge profile"),
            group=CONTAINERS,
        ),
    )
    idle_timeout_s: float = field(
        default=30.0,
        metadata=option(
            "release a drone's container after this long without a request",
            aliases=("--idle-timeout",),
            type=POSITIVE_S,
            group=CONTAINERS,
        ),
    )
    start_timeout_s: float = field(
        default=60.0,
        metadata=option(
            "how long a worker may take to load the model",
            aliases=("--start-timeout",),
            type=POSITIVE_S,
            group=CONTAINERS,
        ),
    )
    job_timeout_s: float = field(
        default=10.0,
        metadata=option(
            "a worker silent this long on one request is killed and restarted",
            aliases=("--job-timeout",),
            type=POSITIVE_S,
            group=CONTAINERS,
        ),
    )
    # Robustness.
    limits: Limits = field(
        default_factory=Limits,
        metadata=option(
            "larger JPEGs get ERROR_TOO_LARGE",
            flag="--max-jpeg-bytes",
            type=MAX_JPEG_BYTES,
            to_field=_limits,
            from_field=lambda lim: lim.max_jpeg_bytes,
            group=ROBUST,
        ),
    )
    max_rate_hz: float = field(
        default=100.0,
        metadata=option(
            "requests/s per drone: beyond it ERROR_OVERLOADED, beyond twice it dropped "
            "without reply; counted",
            aliases=("--max-rate",),
            type=HERTZ,
            group=ROBUST,
        ),
    )
    burst: int = field(default=20, metadata=option("rate-limit burst", type=COUNT, group=ROBUST))
    # Life cycle and observability.
    shutdown_timeout_s: float = field(
        default=2.0,
        metadata=option(
            "on SIGINT/SIGTERM, how long in-flight requests may take to finish",
            aliases=("--shutdown-timeout",),
            type=POSITIVE_S,
            group=LIFE,
        ),
    )
    stats_interval_s: float = field(
        default=10.0,
        metadata=option(
            "time between stats lines and EdgeStats messages",
            aliases=("--stats-interval",),
            type=POSITIVE_S,
            group=LIFE,
        ),
    )
    ready_file: Path | None = field(
        default=None,
        metadata=option(
            "write {offload, pub, pid, ...} endpoints here once serving (for scripts)",
            type=output_file("ready file"),
            group=LIFE,
        ),
    )
    stats_json: Path | None = field(
        default=None,
        metadata=option(
            "keep the latest EdgeStats in this file", type=output_file("stats file"), group=LIFE
        ),
    )

    def lambda_cores(self) -> float:
        return host_cores() if self.total_cores is None else self.total_cores

    def validate(self) -> None:
        check_fields(self)
        if self.lower_bound > self.upper_bound:
            raise ConfigError(
                f"--lower-bound {self.lower_bound} > --upper-bound {self.upper_bound}"
            )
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


@dataclass(frozen=True)
class ProfileSettings:
    """``a3d edge profile``'s settings (its options, declared here once)."""

    name: str = field(
        default="this_edge", metadata=option("profile name", type=non_empty("profile name"))
    )
    engine: str = field(
        default=DEFAULT_ENGINE_KIND, metadata=option("inference engine", choices=ENGINE_KINDS)
    )
    cores_min: float = field(default=0.5, metadata=option("fewest cores measured", type=CORES))
    # None: this machine's cores
    cores_max: float | None = field(
        default=None,
        metadata=option("most cores measured (default: this machine's cores)", type=CORES),
    )
    step: float = field(default=0.1, metadata=option("core-count step (with cgroups)", type=CORES))
    seconds_per_point: float = field(
        default=1.0,
        metadata=option(
            "back-to-back stream length per core count and resolution",
            flag="--per-point-s",
            aliases=("--seconds-per-point",),
            type=POSITIVE_S,
        ),
    )
    min_runs: int = 10
    jpeg_quality: int = 95
    containers: str = field(
        default="auto",
        metadata=option(
            "cgroup: kernel CPU quotas; threads: thread limits only; auto: cgroup if possible",
            choices=CONTAINER_KINDS,
        ),
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.cores_max is not None and self.cores_max < self.cores_min:
            raise ConfigError(f"--cores-max {self.cores_max} < --cores-min {self.cores_min}")


@dataclass(frozen=True, kw_only=True)
class ProfileOutput:
    """Where ``a3d edge profile`` writes its profile, and how it reports it."""

    out: Path = field(
        metadata=option(
            "profile .json to write", aliases=("--output", "-o"), type=output_file("profile")
        )
    )
    overwrite: bool = field(
        default=False, metadata=option("replace an existing --out", negatable=False)
    )
    json: bool = field(
        default=False, metadata=option("print the written profile as JSON", negatable=False)
    )
