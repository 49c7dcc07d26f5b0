"""Default settings of the edge server, importable without numpy or zmq (for ``--help``)."""

from __future__ import annotations

DEFAULT_BIND = "tcp://127.0.0.1:5570"
DEFAULT_PUB_BIND = "tcp://127.0.0.1:5571"
# The paper's bounds (Sec. VIII-A): h = 4 cores, l = 0.8 cores.
DEFAULT_UPPER_BOUND_CORES = 4.0
DEFAULT_LOWER_BOUND_CORES = 0.8
# Shares are enforced in Docker's --cpus granularity.
DEFAULT_STEP_CORES = 0.1
# Until a drone reports its bandwidth the allocator assumes this (a typical good WiFi
# link; the paper's prototype measured up to 54 Mbit/s).
DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S = 10.0
DEFAULT_MAX_JPEG_BYTES = 256 * 1024
ALLOCATOR_NAMES: tuple[str, ...] = ("a3d", "even", "agnostic", "nobounds")
