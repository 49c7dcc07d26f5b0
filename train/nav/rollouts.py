"""Closed-loop data aggregation (DAgger) for the navigation model: fly a candidate, keep
where it went.

A model trained on frames placed by a sampler meets, in flight, the poses its own
errors lead to: the drift out of a bend it entered late, the overshoot, the weave. DAgger
(Ross et al. 2011) flies the candidate, labels what it saw with the expert (here the
geometric labels of :mod:`sim.world.labels`, computed at any pose) and trains on the
aggregate. :func:`fly_rollouts` flies a weight set with the project's own virtual flight
(:func:`sim.flight.virtual_flight.run_virtual_flight`: the onboard logic, the model, the
command law and the multirotor in virtual time) on training routes, each with a random
look (:func:`sim.world.looks.random_look`) and a random appearance, at forced latencies,
and returns the poses logged on ``/sim/vehicle_pose`` up to where each flight ended
(leaving the road included). The frames are rendered later, with new looks, by
:func:`train.nav.dataset.sample_frames` (``visited``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from sim.world.camera import DronePose
from sim.world.looks import random_look
from sim.world.route import Route
from sim.world.route_io import route_to_json

VISITED_NAME = "visited.npz"
FLIGHTS_NAME = "rollouts.json"


@dataclass(frozen=True)
class RolloutPlan:
    """Which flights one DAgger round flies (seeded)."""

    flights: int = 24
    latencies_s: tuple[float, ...] = (0.1, 0.2, 0.35, 0.6)
    v_max_m_s: tuple[float, float] = (2.5, 3.5)
    time_limit_s: float = 60.0
    seed: int = 0


@dataclass(frozen=True)
class Rollout:
    route: str
    latency_s: float
    v_max_m_s: float
    seed: int
    completed: bool
    distance_m: float
    end_reason: str
    poses: int


def pose_from_state(m: Any) -> DronePose:
    """The renderer's pose of an ``a3d.msgs.VehicleState``."""
    p = m.position_ned_m
    return DronePose(p.x, p.y, p.z, m.yaw_rad, m.pitch_rad, m.roll_rad)


def logged_poses(log_path: Path) -> list[DronePose]:
    """The ``/sim/vehicle_pose`` poses of a flight log, in time order."""
    from a3d.flight_log import FlightLogReader

    return [pose_from_state(r.msg) for r in FlightLogReader(log_path).messages("/sim/vehicle_pose")]


def fly_rollouts(
    weights_dir: Path,
    routes: Sequence[Route],
    plan: RolloutPlan,
    work_dir: Path,
    on_flight: Callable[[Rollout], None] | None = None,
) -> tuple[dict[str, list[DronePose]], list[Rollout]]:
    """Fly ``plan.flights`` virtual flights of the weight set in ``weights_dir`` on
    ``routes`` (cycled in a seeded order); (route name -> visited poses, the flights)."""
    from sim.flight.spec import FlightSpec
    from sim.flight.virtual_flight import run_virtual_flight

    if not routes:
        raise ConfigError("rollouts: no routes to fly")
    work_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([plan.seed, 31])
    order = rng.permutation(len(routes))
    visited: dict[str, list[DronePose]] = {}
    flights: list[Rollout] = []
    for k in range(plan.flights):
        route = routes[int(order[k % len(routes)])]
        latency = float(plan.latencies_s[k % len(plan.latencies_s)])
        v_max = float(rng.uniform(*plan.v_max_m_s))
        seed = int(rng.integers(0, 2**31 - 1))
        look = random_look(route, np.random.default_rng([seed, 32]))
        route_file = work_dir / f"route-{k:03d}.json"
        route_file.write_text(json.dumps(route_to_json(look)), encoding="utf-8")
        log = work_dir / f"flight-{k:03d}.mcap"
        summary = run_virtual_flight(
            FlightSpec(
                route=str(route_file),
                clock="virtual",
                weights=str(weights_dir),
                forced_latency_s=latency,
                seed=seed % 1_000_000,
                log=log,
                time_limit_s=plan.time_limit_s,
                v_max_m_s=v_max,
                appearance="random",
            )
        )
        poses = logged_poses(log)
        log.unlink()
        route_file.unlink()
        visited.setdefault(route.name, []).extend(poses)
        r = Rollout(
            route.name,
            latency,
            round(v_max, 3),
            seed,
            bool(summary.completed),
            float(summary.distance_m),
            summary.end_reason,
            len(poses),
        )
        flights.append(r)
        if on_flight is not None:
            on_flight(r)
    return visited, flights


def save_visited(
    out_dir: Path, visited: Mapping[str, Sequence[DronePose]], flights: Sequence[Rollout]
) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [n for n, ps in visited.items() for _ in ps]
    a = np.array(
        [(p.north_m, p.east_m, p.down_m, p.yaw_rad, p.pitch_rad, p.roll_rad)
         for ps in visited.values() for p in ps],
        np.float64,
    ).reshape(-1, 6)  # fmt: skip
    path = out_dir / VISITED_NAME
    np.savez(path, route=np.array(names, dtype=str), pose=a)
    (out_dir / FLIGHTS_NAME).write_text(
        json.dumps([asdict(f) for f in flights], indent=1), encoding="utf-8"
    )
    return path


def load_visited(paths: Sequence[Path]) -> dict[str, list[DronePose]]:
    """The union of the visited poses saved in ``paths`` (files of :func:`save_visited`)."""
    out: dict[str, list[DronePose]] = {}
    for path in paths:
        try:
            with np.load(path, allow_pickle=False) as z:
                names, poses = z["route"], z["pose"]
        except (OSError, KeyError, ValueError) as exc:
            raise ConfigError(f"visited poses {path} cannot be read: {exc}") from exc
        for name, p in zip(names, poses, strict=True):
            if all(math.isfinite(float(x)) for x in p):
                out.setdefault(str(name), []).append(DronePose(*(float(x) for x in p)))
    return out


def rollout_stats(flights: Sequence[Rollout]) -> dict[str, float]:
    """Completed share and mean distance of a round's flights (its closed-loop score on
    training routes)."""
    if not flights:
        return {"flights": 0, "completed": math.nan, "distance_m": math.nan}
    return {
        "flights": len(flights),
        "completed": sum(f.completed for f in flights) / len(flights),
        "distance_m": float(np.mean([f.distance_m for f in flights])),
    }
