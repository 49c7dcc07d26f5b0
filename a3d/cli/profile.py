"""``a3d profile``: measure this machine's navigation-model latency as an onboard device
profile (the companion computer's; the edge server's is ``a3d edge profile``).

Heavy imports (torch, ONNX Runtime) happen inside the handler, so ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from a3d.options.types import COUNT, count, non_empty, output_file


def register(sub: argparse._SubParsersAction[Any]) -> None:
    pr = sub.add_parser(
        "profile",
        help="measure the navigation model's latency here, as an onboard device profile",
        description=(
            "Time the shipped navigation model at 448, 224 and 112 px on this machine and "
            "write an onboard device profile (the edge server's is `a3d edge profile`)."
        ),
    )
    pr.add_argument(
        "--out", type=output_file("profile"), required=True, help="profile JSON to write"
    )
    pr.add_argument("--name", default="this_machine", type=non_empty("name"), help="profile name")
    pr.add_argument("--engine", default="fastest", choices=_engines(), help="inference engine")
    pr.add_argument("--threads", type=COUNT, default=1, help="inference threads")
    pr.add_argument("--runs", type=count(3), default=50, help="timed runs each")
    pr.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    pr.set_defaults(func=_profile)


def _engines() -> tuple[str, ...]:
    from a3d.engine_kinds import ENGINE_KINDS

    return ENGINE_KINDS


def _profile(ns: argparse.Namespace) -> int:
    import platform
    import time

    import numpy as np

    from a3d.device_profile import OnboardProfile, profile_to_json
    from a3d.nav import load_engine
    from a3d.safe_output import check_new_output, write_atomic

    check_new_output(ns.out, "profile", overwrite=ns.overwrite, flag="--out")  # before timing
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, size=(448, 448, 3), dtype=np.uint8)
    lat: dict[int, float] = {}
    with load_engine(ns.engine, threads=ns.threads) as engine:
        for res in (448, 224, 112):
            for _ in range(3):
                engine.infer(frame, res)
            times = []
            for _ in range(ns.runs):
                t0 = time.perf_counter()
                engine.infer(frame, res)
                times.append(time.perf_counter() - t0)
            lat[res] = float(np.median(times))
            print(f"{res} px: median {lat[res] * 1e3:.2f} ms over {ns.runs} runs")
        desc = engine.describe()
    source = (
        f"measured by `a3d profile` on {platform.node()} ({platform.machine()}, "
        f"{platform.processor() or 'cpu'}): {desc}; median of "
        f"{ns.runs} runs of resize + inference on a 448x448 frame"
    )
    prof = OnboardProfile(ns.name, lat, source)
    write_atomic(ns.out, json.dumps(profile_to_json(prof), indent=2) + "\n", overwrite=ns.overwrite)
    print(f"wrote {ns.out}")
    return 0
