"""A study's grid: its flights as specs, each keyed by the hash of its spec. Pure.

A flight of a study is a :class:`Trial`: the cell of the summary it belongs to (route,
policy, swept value) and the full :class:`FlightSpec` it flies (Ray Tune's "a trial is a
config"). Its key is a stable hash of the spec's JSON, seed included and the log path
left out (where a flight's log goes is not what it flies): the results store holds one
row per key, so a rerun of the same grid skips every finished flight and a killed study
resumes where it stopped, while a changed option is a new flight.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from sim.flight.spec import FlightSpec

# The fields of a spec that say where the flight's outputs go, not what it flies.
OUTPUT_FIELDS = frozenset({"log", "overwrite"})
KEY_HEX_DIGITS = 16


def spec_dict(spec: FlightSpec) -> dict[str, Any]:
    """The spec as JSON-able values (tuples as lists), without the output fields."""

    def plain(x: Any) -> Any:
        if isinstance(x, tuple | list):
            return [plain(v) for v in x]
        if isinstance(x, Path):
            return str(x)
        return x

    return {
        f.name: plain(getattr(spec, f.name))
        for f in dataclasses.fields(spec)
        if f.name not in OUTPUT_FIELDS
    }


def spec_from_dict(
    data: dict[str, Any], log: Path | None = None, *, overwrite: bool = False
) -> FlightSpec:
    """The inverse of :func:`spec_dict` (lists back to tuples), with the log path (and
    whether an earlier log there, e.g. a failed try's, is replaced)."""

    def tupled(x: Any) -> Any:
        return tuple(tupled(v) for v in x) if isinstance(x, list) else x

    names = {f.name for f in dataclasses.fields(FlightSpec)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"a study row's spec has unknown fields {unknown}: a newer a3d wrote it")
    # a spec written before a field existed flew that field's old value, not its default
    data = {**KEY_OMITTED_AT, **data}
    return FlightSpec(**{k: tupled(v) for k, v in data.items()}, log=log, overwrite=overwrite)


# Spec fields added after results directories existed, left out of the key at these
# values (what every older flight was), so an upgrade does not orphan their rows. The
# command law became pursuit by default later: a row without it flew dronet.
KEY_OMITTED_AT = {"pilot": "model", "command_law": "dronet"}


def flight_key(spec: FlightSpec) -> str:
    """Stable hash of the spec's JSON (sorted keys): the flight's identity in a study."""
    d = {k: v for k, v in spec_dict(spec).items() if KEY_OMITTED_AT.get(k, object()) != v}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_HEX_DIGITS]


# The fields a study sets per flight (its grid's axes, which may grow between runs into
# one results folder); every other field of the base spec is the grid's identity.
AXIS_FIELDS = frozenset(
    {"route", "seed", "policy", "traces", "allocator", "drones", "forced_latency_s", "clock"}
)
SWEPT_FIELD = {"vmax": "v_max_m_s", "multi-drone": "edge_cores"}


def grid_identity(study: StudyDef, opts: StudyOptions) -> dict[str, Any]:
    """The settings every flight of the grid shares: a results folder holds one such."""
    swept = SWEPT_FIELD.get(study.name)
    grid = {k: v for k, v in spec_dict(opts.base).items() if k not in AXIS_FIELDS and k != swept}
    grid["action"] = opts.action
    return grid


@dataclass(frozen=True)
class Trial:
    """One flight of a study and the summary cell it counts in."""

    study: str
    route: str
    policy: str  # the cell's label: the policy, or the allocator in the multi-drone study
    x_name: str
    x: float | None
    seed: int
    spec: FlightSpec
    key: str = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "key", flight_key(self.spec))

    @property
    def command_law(self) -> str:
        return self.spec.command_law


@dataclass(frozen=True)
class StudyOptions:
    """What a study is asked to fly; empty tuples mean the study's defaults."""

    routes: tuple[str, ...] = ("campus",)
    policies: tuple[str, ...] = ()
    seeds: int = 10
    values: tuple[float, ...] = ()  # the swept values (lambda in the multi-drone study)
    traces: tuple[str, ...] = ()  # pooled into each cell (vmax, latency, epsilon, policies)
    allocators: tuple[str, ...] = ()  # multi-drone
    drones: tuple[int, ...] = ()  # multi-drone: N
    command_laws: tuple[str, ...] = ()  # each cell flown under each (default: base's)
    base: FlightSpec = field(default_factory=lambda: FlightSpec(clock="virtual"))
    action: str | None = None  # the action of policy fixed (its flights only)


@dataclass(frozen=True)
class StudyDef:
    """A built-in study: what it sweeps, its defaults and what its figure shows."""

    name: str
    help: str
    x_name: str  # the swept quantity ("none" for the policies study)
    default_values: tuple[float, ...] = ()
    default_policies: tuple[str, ...] = ()
    sweeps_traces: bool = True  # --traces pools several traces into a cell


COMPARED_POLICIES = ("a3d", "a3d-lat", "local", "offload", "dynamic")
ALLOCATORS = ("a3d", "even", "agnostic", "nobounds")
# The held-out levels B1..B4 of docs/scheduler.md as constant links (their means, Mbit/s).
BANDWIDTH_LEVELS_MBIT_S = (2.3, 1.4, 0.6, 0.3)

STUDIES: dict[str, StudyDef] = {
    s.name: s
    for s in (
        StudyDef(
            "latency",
            "flight distance against a forced end-to-end latency (448 px on board, "
            "applied L after capture; paper Fig. 3 left, Fig. 13a)",
            "forced_latency_s",
            (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0),
        ),
        StudyDef(
            "vmax",
            "policies x v_max x traces: distance and QoN against v_max (Fig. 14e-f)",
            "v_max_m_s",
            (1.5, 3.0, 4.5, 6.0),
            COMPARED_POLICIES,
        ),
        StudyDef(
            "bandwidth",
            "policies x constant links at the levels B1..B4: distance against bandwidth (Fig. 14d)",
            "bandwidth_mbit_s",
            BANDWIDTH_LEVELS_MBIT_S,
            COMPARED_POLICIES,
            sweeps_traces=False,
        ),
        StudyDef(
            "epsilon",
            "QoN and distance against epsilon, recomputed from the same flights' logs (Fig. 4)",
            "epsilon_rad",
            (0.05, 0.07, 0.09, 0.11, 0.13, 0.15, 0.17, 0.19, 0.21),
            ("a3d",),
        ),
        StudyDef(
            "multi-drone",
            "allocators x lambda x N drones sharing one edge, distance and QoN per drone (Fig. 15)",
            "edge_cores",
            (4.0, 6.0, 8.0, 10.0, 12.0),
            ("a3d",),
            sweeps_traces=False,
        ),
        StudyDef(
            "policies",
            "any policies x routes x seeds: the general comparison",
            "none",
            (),
            COMPARED_POLICIES,
        ),
    )
}


def _or(given: Sequence[Any], default: Sequence[Any]) -> tuple[Any, ...]:
    return tuple(given) if given else tuple(default)


def multi_drone_x_name(lambdas: Sequence[float], drones: Sequence[int], n: int) -> str:
    """The multi-drone cells' x: lambda, unless only N is swept; the other named fixed."""
    if len(lambdas) == 1 and len(drones) > 1:
        return f"drones@edge_cores={lambdas[0]:g}"
    return f"edge_cores@drones={n}"


def expand(study: StudyDef, opts: StudyOptions) -> list[Trial]:
    """Every flight of the study, in the order they are flown (cells first, then seeds).

    The same spec reached twice (a value given twice) is one flight.
    """
    if opts.seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {opts.seeds}")
    if not opts.routes:
        raise ConfigError("--route: at least one route")
    base = dataclasses.replace(opts.base, clock="virtual")
    values = _or(opts.values, study.default_values)
    policies = _or(opts.policies, study.default_policies)
    traces = _or(opts.traces, base.traces)
    if opts.traces and not study.sweeps_traces:
        raise ConfigError(f"the {study.name} study sets the traces itself: no --trace")
    seeds = range(opts.seeds)
    laws = _or(opts.command_laws, (base.command_law,))
    out: list[Trial] = []

    def add(route: str, label: str, x_name: str, x: float | None, seed: int, **kw: Any) -> None:
        for law in laws:
            spec = dataclasses.replace(base, route=route, seed=seed, command_law=law, **kw)
            out.append(Trial(study.name, route, label, x_name, x, seed, spec))

    name = study.name
    if name == "latency":
        if opts.policies:
            raise ConfigError(
                "the latency study flies 448 px on board at the forced latency: no --policy"
            )
        for route, lat, trace, seed in itertools.product(opts.routes, values, traces, seeds):
            add(route, "fixed", study.x_name, lat, seed, forced_latency_s=lat, traces=(trace,))
    elif name in ("vmax", "bandwidth", "epsilon", "policies"):
        swept: tuple[float | None, ...] = values if name in ("vmax", "bandwidth") else (None,)
        for route, pol, x, trace, seed in itertools.product(
            opts.routes, policies, swept, traces, seeds
        ):
            kw: dict[str, Any] = {"policy": pol, "traces": (trace,)}
            if pol == "fixed":
                kw["action"] = opts.action
            if name == "vmax":
                kw["v_max_m_s"] = x
            elif name == "bandwidth":
                kw["traces"] = (f"const:{x:g}",)
            add(route, pol, study.x_name, x, seed, **kw)
    elif name == "multi-drone":
        if len(policies) != 1:
            raise ConfigError("the multi-drone study compares allocators: one --policy at most")
        allocators = _or(opts.allocators, ALLOCATORS)
        bad = sorted(set(allocators) - set(ALLOCATORS))
        if bad:
            raise ConfigError(f"unknown allocators {bad}; known: {', '.join(ALLOCATORS)}")
        drones = _or(opts.drones, (4,))
        for route, alloc, lam, n, seed in itertools.product(
            opts.routes, allocators, values, drones, seeds
        ):
            x_name = multi_drone_x_name(values, drones, n)
            x = float(n) if x_name.startswith("drones") else lam
            add(route, alloc, x_name, x, seed, policy=policies[0], allocator=alloc,
                edge_cores=lam, drones=n)  # fmt: skip
    else:
        raise ConfigError(f"unknown study {name!r}; known: {', '.join(STUDIES)}")
    seen: set[str] = set()
    unique = []
    for t in out:
        if t.key not in seen:
            seen.add(t.key)
            unique.append(t)
    return unique
