"""Naming a bandwidth trace on the command line.

* a path: a trace file in either format (``sim.traces.loaders``);
* ``synthetic:NAME``: one of the shipped synthetic held-out traces (``synth_b1_0`` ...
  ``synth_b4_1``, richest to poorest), generated from the shipped fit, no download;
* ``synthetic:SEED[xSCALE]``: a fresh synthetic trace from a seed, its rates times SCALE;
* ``const:MBIT``: a constant link (``const:0`` is a dead link).
"""

from __future__ import annotations

from pathlib import Path

from a3d.errors import ConfigError
from sim.traces.loaders import load_trace
from sim.traces.markov import load_model
from sim.traces.sets import heldout_traces
from sim.traces.trace import BandwidthTrace

DEFAULT_TRACE = "synthetic:synth_b1_0"
_SYNTH_DURATION_S = 600.0


def resolve_trace(spec: str) -> BandwidthTrace:
    kind, sep, arg = spec.partition(":")
    if sep and kind == "const":
        try:
            rate = float(arg)
        except ValueError:
            raise ConfigError(f"trace {spec!r}: const needs Mbit/s, e.g. const:2.5") from None
        if not rate >= 0:
            raise ConfigError(f"trace {spec!r}: bandwidth must be >= 0")
        return BandwidthTrace(f"const_{arg}", [0.0], [rate], period_s=3600.0)
    if sep and kind == "synthetic":
        held = {t.name: t for t in heldout_traces()}
        if arg in held:
            return held[arg]
        seed_text, _, scale_text = arg.partition("x")
        try:
            seed, scale = int(seed_text), float(scale_text or "1")
        except ValueError:
            raise ConfigError(
                f"trace {spec!r}: synthetic takes one of {sorted(held)} or SEED[xSCALE]"
            ) from None
        return load_model().generate(seed, _SYNTH_DURATION_S, scale, name=f"synth_{arg}")
    path = Path(spec)
    if not path.exists():
        raise ConfigError(
            f"no trace file {spec!r} (give a path, synthetic:NAME, synthetic:SEED or const:MBIT)"
        )
    return load_trace(path)
