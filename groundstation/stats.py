"""The edge server's counters: every request, refusal and drop is counted somewhere.

Server-wide counters (``received``, ``malformed``, ``auth_denied``, ``flood_dropped``, one
``error_<name>`` per error code, ...) and per-drone ones, published as ``EdgeStats`` on
the PUB socket and summarised in a log line every stats interval.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from a3d.msgs import EdgeAllocation
from a3d.msgs.edge_pb2 import EdgeDroneStats, EdgeStats
from groundstation.protocol import error_name


@dataclass
class DroneCounters:
    requests: int = 0
    served: int = 0
    errors: Counter[str] = field(default_factory=Counter)
    cpu_time_ns: int = 0


class EdgeCounters:
    def __init__(self) -> None:
        self.server: Counter[str] = Counter()
        self.drones: dict[str, DroneCounters] = {}

    def drone(self, drone_id: str) -> DroneCounters:
        c = self.drones.get(drone_id)
        if c is None:
            c = self.drones[drone_id] = DroneCounters()
        return c

    def forget(self, active: set[str], keep: int) -> None:
        """Drop the oldest departed drones' counters beyond ``keep`` entries."""
        departed = [d for d in self.drones if d not in active]
        for d in departed[: max(0, len(self.drones) - keep)]:
            del self.drones[d]

    def count(self, name: str, n: int = 1) -> None:
        self.server[name] += n

    def count_error(self, error: int, drone_id: str | None) -> None:
        name = error_name(error)
        self.server[f"error_{name}"] += 1
        # Per-drone only for drones that exist: an unknown id must not grow this table.
        if drone_id is not None and drone_id in self.drones:
            self.drones[drone_id].errors[name] += 1

    def snapshot(
        self,
        now_ns: int,
        allocations: dict[str, EdgeAllocation],
        restarts: dict[str, int],
        bandwidths: dict[str, float],
        epoch: int,
        controller: str,
    ) -> EdgeStats:
        msg = EdgeStats(timestamp_ns=now_ns, allocation_epoch=epoch, controller=controller)
        for k, v in sorted(self.server.items()):
            msg.counters[k] = v
        for drone_id, c in self.drones.items():
            alloc = allocations.get(drone_id)
            d = EdgeDroneStats(
                drone_id=drone_id,
                requests=c.requests,
                served=c.served,
                worker_restarts=restarts.get(drone_id, 0),
                allocated_cores=alloc.allocated_cores if alloc else math.nan,
                enforced_cores=alloc.enforced_cores if alloc else math.nan,
                bandwidth_mbit_s=bandwidths.get(drone_id, math.nan),
                cpu_time_s=c.cpu_time_ns / 1e9,
            )
            for k, v in sorted(c.errors.items()):
                d.errors[k] = v
            msg.drones.append(d)
        return msg


def stats_to_dict(stats: EdgeStats) -> dict[str, Any]:
    """Plain JSON types (protobuf's own JSON mapping writes 64-bit counters as strings)."""
    return {
        "timestamp_ns": stats.timestamp_ns,
        "allocation_epoch": stats.allocation_epoch,
        "controller": stats.controller,
        "counters": dict(sorted(stats.counters.items())),
        "drones": [
            {
                "drone_id": d.drone_id,
                "requests": d.requests,
                "served": d.served,
                "errors": dict(sorted(d.errors.items())),
                "worker_restarts": d.worker_restarts,
                "allocated_cores": _json_float(d.allocated_cores),
                "enforced_cores": _json_float(d.enforced_cores),
                "bandwidth_mbit_s": _json_float(d.bandwidth_mbit_s),
                "cpu_time_s": d.cpu_time_s,
            }
            for d in stats.drones
        ],
    }


def _json_float(v: float) -> float | None:
    return v if math.isfinite(v) else None


def stats_line(stats: EdgeStats, active: Iterable[str]) -> str:
    """One log line: the server counters and each active drone's served/errors/share."""
    counters = " ".join(f"{k}={v}" for k, v in sorted(stats.counters.items()))
    live = set(active)
    drones = "; ".join(
        f"{d.drone_id}: served={d.served} errors={sum(d.errors.values())} "
        f"cores={d.enforced_cores:.1f} restarts={d.worker_restarts}"
        for d in stats.drones
        if d.drone_id in live
    )
    return f"stats epoch={stats.allocation_epoch} {counters} | {drones or 'no drones'}"
