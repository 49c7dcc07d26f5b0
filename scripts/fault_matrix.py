"""The fault matrix of docs/hil.md: each part killed mid-flight, in real and virtual time.

    .venv/bin/python scripts/fault_matrix.py [--route campus] [--kill-s 20] [--out DIR]

One flight per (part, clock) with ``a3d hil run --kill PART@S`` semantics (the default
HIL flight otherwise: campus, the trained A3D scheduler, the default trace); prints the
markdown table (how the flight ended, decisions that fell back after the kill, the longest
setpoint gap, whether the log is whole, the exit code) and the CPU it ran on.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
from pathlib import Path

from hil.scenario.fault_matrix import CLOCKS, HEADER, PARTS, fault_matrix
from sim.flight.spec import FlightSpec


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown CPU"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--route", default="campus", help="shipped route name or route file")
    ap.add_argument("--policy", default="a3d", help="scheduler policy")
    ap.add_argument("--trace", default=None, help="bandwidth trace (default: the HIL default)")
    ap.add_argument("--kill-s", type=float, default=20.0, help="seconds after take-off [s]")
    ap.add_argument("--parts", default=",".join(PARTS), help="comma list of parts to kill")
    ap.add_argument("--clocks", default=",".join(CLOCKS), help="comma list: real,virtual")
    ap.add_argument("--out", type=Path, default=None, help="where the flight logs go")
    ns = ap.parse_args()
    out = ns.out or Path(tempfile.mkdtemp(prefix="a3d-fault-matrix-"))
    out.mkdir(parents=True, exist_ok=True)
    spec = FlightSpec(route=ns.route, policy=ns.policy)
    if ns.trace:
        spec = FlightSpec(route=ns.route, policy=ns.policy, traces=(ns.trace,))
    rows = fault_matrix(spec, ns.kill_s, out, ns.parts.split(","), ns.clocks.split(","))
    print(f"fault matrix: {ns.route}, {ns.policy}, kill at {ns.kill_s:g} s, on {_cpu()}")
    print(HEADER)
    for r in rows:
        print(r.markdown())
    print(f"logs: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
