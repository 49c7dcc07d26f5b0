"""``a3d profile``: this machine's navigation-model latency as an onboard device profile
(the companion computer's; the edge server's is ``a3d edge profile``). The options are
the fields of :class:`OnboardProfileSettings`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from a3d.engine_kinds import DEFAULT_ENGINE_KIND, ENGINE_KINDS
from a3d.options.settings import option
from a3d.options.types import COUNT, count, non_empty, output_file

WARMUP_RUNS = 3
PROFILED_PX = (448, 224, 112)


@dataclass(frozen=True, kw_only=True)
class OnboardProfileSettings:
    out: Path = field(metadata=option("profile JSON to write", type=output_file("profile")))
    name: str = field(
        default="this_machine", metadata=option("profile name", type=non_empty("name"))
    )
    engine: str = field(
        default=DEFAULT_ENGINE_KIND, metadata=option("inference engine", choices=ENGINE_KINDS)
    )
    threads: int = field(default=1, metadata=option("inference threads", type=COUNT))
    runs: int = field(default=50, metadata=option("timed runs each", type=count(3)))
    overwrite: bool = field(
        default=False, metadata=option("replace an existing --out", negatable=False)
    )


def measure_onboard_profile(s: OnboardProfileSettings) -> None:
    """Time resize + inference of a 448x448 frame at each resolution (the median of
    ``s.runs`` after warm-up runs) and write the profile to ``s.out`` (whole; an existing
    one kept unless ``s.overwrite``, checked before the timing starts)."""
    import json
    import platform
    import time

    import numpy as np

    from a3d.device_profile import OnboardProfile, profile_to_json
    from a3d.nav import load_engine
    from a3d.safe_output import check_new_output, write_atomic

    check_new_output(s.out, "profile", overwrite=s.overwrite, flag="--out")  # before timing
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, size=(448, 448, 3), dtype=np.uint8)
    lat: dict[int, float] = {}
    with load_engine(s.engine, threads=s.threads) as engine:
        for res in PROFILED_PX:
            for _ in range(WARMUP_RUNS):
                engine.infer(frame, res)
            times = []
            for _ in range(s.runs):
                t0 = time.perf_counter()
                engine.infer(frame, res)
                times.append(time.perf_counter() - t0)
            lat[res] = float(np.median(times))
            print(f"{res} px: median {lat[res] * 1e3:.2f} ms over {s.runs} runs")
        desc = engine.describe()
    source = (
        f"measured by `a3d profile` on {platform.node()} ({platform.machine()}, "
        f"{platform.processor() or 'cpu'}): {desc}; median of "
        f"{s.runs} runs of resize + inference on a 448x448 frame"
    )
    prof = OnboardProfile(s.name, lat, source)
    write_atomic(s.out, json.dumps(profile_to_json(prof), indent=2) + "\n", overwrite=s.overwrite)
    print(f"wrote {s.out}")
