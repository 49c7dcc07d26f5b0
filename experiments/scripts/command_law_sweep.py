"""Tune the pursuit law: virtual flights over routes x v_max x gains x seeds, in process.

    .venv/bin/python experiments/scripts/command_law_sweep.py --route narrow_bends \
        --v-max 1,3,6 --gain 1,1.5,2 --seeds 2 --pilot label --latency-s 0.1

Each flight is ``a3d hil run --clock virtual`` with the pursuit law's ``pursuit_gain``
set to each ``--gain`` (not an option of the stack: a tuning knob), or with
``--command-law dronet`` DroNet's law. Prints one line per flight: completed, distance,
and the largest lateral offset from the centre line over the flight in the road's half
widths (1 = the edge), read from the flight's pose log, which says how close a completed
flight came to leaving. Without ``--forced-latency`` the flights fly ``--policy``.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import tempfile
from pathlib import Path

from a3d.flight_log import FlightLogReader
from a3d.msgs import VehicleState
from onboard.core.command_law import CommandLawConfig
from sim.flight import virtual_flight
from sim.flight.spec import FlightSpec
from sim.world.route_io import load_route


def floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def max_offset_frac(log_path: str, route_name: str) -> float:
    """The largest |lateral offset| / half width over the flight's logged poses."""
    route = load_route(route_name)
    hint: float | None = None
    worst = 0.0
    for r in FlightLogReader(log_path).messages("/sim/vehicle_pose"):
        m = r.msg
        if not isinstance(m, VehicleState):
            continue
        p = route.project(m.position_ned_m.x, m.position_ned_m.y, hint)
        hint = p.s_m
        if 0.5 < p.s_m < route.length_m - 1.0:
            worst = max(worst, abs(p.lateral_m) / route.half_width_m)
    return worst


def fly(spec: FlightSpec, gain: float) -> dict[str, object]:
    law = functools.partial(CommandLawConfig, pursuit_gain=gain)
    original = getattr(virtual_flight, "CommandLawConfig")  # noqa: B009
    setattr(virtual_flight, "CommandLawConfig", law)  # noqa: B010
    try:
        s = virtual_flight.run_virtual_flight(spec)
    finally:
        setattr(virtual_flight, "CommandLawConfig", original)  # noqa: B010
    return {
        "completed": s.completed,
        "distance_m": round(s.distance_m, 1),
        "offset_frac": round(max_offset_frac(s.log_path, spec.route), 2),
        "end": s.end_reason,
        "wall_s": s.spec.get("wall_time_s"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--route", action="append", required=True)
    ap.add_argument("--v-max", type=floats, default=[3.0])
    ap.add_argument("--gain", type=floats, default=[1.0])
    ap.add_argument("--command-law", default="pursuit", choices=("pursuit", "dronet"))
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--pilot", default="model")
    ap.add_argument("--latency-s", type=float, default=None, help="forced latency")
    ap.add_argument("--policy", default="a3d")
    ap.add_argument("--json", action="store_true")
    ns = ap.parse_args(argv)
    gains = ns.gain if ns.command_law == "pursuit" else [math.nan]
    with tempfile.TemporaryDirectory(prefix="law-sweep-") as tmp:
        for route in ns.route:
            for v in ns.v_max:
                for g in gains:
                    for seed in range(ns.first_seed, ns.first_seed + ns.seeds):
                        spec = FlightSpec(
                            route=route,
                            clock="virtual",
                            v_max_m_s=v,
                            command_law=ns.command_law,
                            pilot=ns.pilot,
                            forced_latency_s=ns.latency_s,
                            policy=ns.policy,
                            seed=seed,
                            log=Path(tmp) / "flight.mcap",
                        )
                        r = fly(spec, 1.0 if math.isnan(g) else g)
                        row = {"route": route, "v_max": v, "law": ns.command_law, "gain": g,
                               "seed": seed, **r}  # fmt: skip
                        if ns.json:
                            print(json.dumps(row), flush=True)
                        else:
                            print(
                                f"{Path(route).stem} v={v:g} {ns.command_law} gain={g:g} "
                                f"seed={seed}: {'OK ' if r['completed'] else 'off'} "
                                f"{r['distance_m']:7.1f} m, max offset {r['offset_frac']:.2f}"
                                f" ({r['end']})",
                                flush=True,
                            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
