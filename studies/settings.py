"""What ``a3d study NAME`` is asked to fly: its options, declared once as the fields of
:class:`StudySettings` (each study adds those it has), and the grid they make.

The flight settings a study does not sweep (v_max, lambda, the profiles, the pilot)
default to :class:`~sim.flight.spec.FlightSpec`'s, so a study flies what ``a3d hil run``
would; each swept quantity has its own field, defaulting to its study's values.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.options.settings import default_of, option
from a3d.options.types import (
    CORES,
    COUNT,
    POSITIVE,
    POSITIVE_S,
    count,
    input_dir,
    name_or_text_file,
    non_empty,
    output_path,
    parsed_by,
)
from a3d.scheduler.policies import POLICY_NAMES
from onboard.config import DEFAULT_COMMAND_LAW, SPEED_M_S
from onboard.core.command_law import COMMAND_LAWS
from sim.flight.spec import ACTION, EDGE_PROFILE, ONBOARD_PROFILE, ROUTE_FILE, FlightSpec
from sim.geometric_pilot import PilotSpec
from studies.grid import ALLOCATORS, STUDIES, StudyDef, StudyOptions


def comma_list(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    """One value, or the last release's comma list of them, each checked by ``kind``."""

    def parse(text: str) -> list[Any]:
        values = [kind(v.strip()) for v in text.split(",") if v.strip()]
        if not values:
            raise argparse.ArgumentTypeError(f"expected a value, got {text!r}")
        return values

    parse.__name__ = getattr(kind, "__name__", "value")
    return parse


def one_of(names: tuple[str, ...], what: str) -> Callable[[str], str]:
    """A name among ``names``; the error lists them."""

    def check(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r}; known: {', '.join(names)}")
        return text

    check.__name__ = what
    return check


def _listed(help_text: str, kind: Callable[[str], Any], **kw: Any) -> dict[str, Any]:
    """A list option: the flag repeated (a value may also be a comma list, as the last
    release's plural option, still accepted)."""
    return option(help_text + "; repeatable", type=comma_list(kind), repeat=True, split=True,
                  to_field=tuple, **kw)  # fmt: skip


def _swept(study: str, help_text: str, flag: str, kind: Callable[[str], Any]) -> Any:
    return field(
        default=STUDIES[study].default_values, metadata=_listed(help_text, kind, flag=flag)
    )


def default_out_dir(study: str) -> Path:
    """Where a study writes its rows, summary, figure and report unless told (--out)."""
    return Path("logs") / "studies" / study


@dataclass(frozen=True)
class StudySettings:
    """The options of the ``a3d study`` commands (and keys of their ``--config``)."""

    routes: tuple[str, ...] = field(
        default=default_of(StudyOptions, "routes"),
        metadata=_listed(
            "a route, name or file", ROUTE_FILE, flag="--route", aliases=("--routes",)
        ),
    )
    # () for the study's own (StudyDef.default_policies)
    policies: tuple[str, ...] = field(
        default=(),
        metadata=_listed(
            "a scheduler policy",
            one_of(POLICY_NAMES, "policy"),
            flag="--policy",
            aliases=("--policies",),
        ),
    )
    seeds: int = field(
        default=default_of(StudyOptions, "seeds"),
        metadata=option("seeds 0..N-1 per cell", type=COUNT),
    )
    # The swept values, one field per study (the flag names the quantity).
    latencies_s: tuple[float, ...] = _swept(
        "latency", "forced end-to-end latencies L [s]", "--latency-s", POSITIVE
    )
    v_max_values_m_s: tuple[float, ...] = _swept("vmax", "v_max values [m/s]", "--v-max", POSITIVE)
    bandwidths_mbit_s: tuple[float, ...] = _swept(
        "bandwidth", "constant link rates [Mbit/s]", "--bandwidth-mbit", POSITIVE
    )
    epsilons_rad: tuple[float, ...] = _swept(
        "epsilon", "epsilons [rad] the QoN is recomputed at", "--epsilon", POSITIVE
    )
    lambdas: tuple[float, ...] = _swept(
        "multi-drone", "lambda: the edge cores the allocator divides", "--edge-cores", POSITIVE
    )
    drones: tuple[int, ...] = field(
        default=(4,), metadata=_listed("N: drones flying at once", count(1, 15))
    )
    allocators: tuple[str, ...] = field(
        default=ALLOCATORS,
        metadata=_listed(
            "an edge allocator",
            one_of(ALLOCATORS, "allocator"),
            flag="--allocator",
            aliases=("--allocators",),
        ),
    )
    edge_cores: float = field(
        default=default_of(FlightSpec, "edge_cores"),
        metadata=option("lambda, the edge's cores", type=CORES),
    )
    # () for the flight's own
    traces: tuple[str, ...] = field(
        default=(),
        metadata=_listed(
            "a bandwidth trace (file, synthetic:NAME, const:MBIT), several pooled into each "
            "cell (default: the flight's, synthetic:synth_b1_0)",
            name_or_text_file("trace file"),
            flag="--trace",
            aliases=("--traces",),
        ),
    )
    v_max_m_s: float = field(
        default=default_of(FlightSpec, "v_max_m_s"),
        metadata=option("v_max [m/s]", flag="--v-max", type=SPEED_M_S),
    )
    action: str | None = field(
        default=None, metadata=option("the action of policy fixed, e.g. 448/edge-q60", type=ACTION)
    )
    device_profile: str = field(
        default=default_of(FlightSpec, "device_profile"),
        metadata=option(
            "onboard device profile, name or file",
            flag="--onboard-profile",
            aliases=("--device-profile",),
            metavar="PROFILE",
            type=ONBOARD_PROFILE,
        ),
    )
    edge_profile: str = field(
        default=default_of(FlightSpec, "edge_profile"),
        metadata=option("edge device profile, name or file", type=EDGE_PROFILE),
    )
    time_limit_s: float | None = field(
        default=None,
        metadata=option(
            "flight time at most (default: 3x the route at v_max + 60)",
            aliases=("--time-limit",),
            metavar="S",
            type=POSITIVE_S,
        ),
    )
    weights: str | None = field(
        default=None,
        metadata=option("the weight set folder", type=input_dir("weight set"), to_field=str),
    )
    command_laws: tuple[str, ...] = field(
        default=(DEFAULT_COMMAND_LAW,),
        metadata=_listed(
            "a command law (pursuit, dronet), each cell flown under each",
            one_of(COMMAND_LAWS, "command law"),
            flag="--command-law",
        ),
    )
    pilot: str = field(
        default=default_of(FlightSpec, "pilot"),
        metadata=option(
            "who decides: the model, or label (label:K): each frame pose's steering label "
            "(times K) and collision label, a perfect perceiver; label:K,bias=B,noise=S adds "
            "a model's error (rad; corr=L correlates the noise over L m of road), near=N,far=F "
            "move the label's look-ahead points (m)",
            type=parsed_by(PilotSpec.parse, "pilot"),
        ),
    )
    # None: studies/NAME
    out: Path | None = field(
        default=None,
        metadata=option("results folder", type=output_path("results folder", folder=True)),
    )
    executor: str = field(
        default="local",
        metadata=option(
            "where the flights run: local worker processes, or tasks on a Ray cluster",
            aliases=("--engine",),
            choices=("local", "ray"),
        ),
    )
    workers: int | None = field(
        default=None, metadata=option("local worker processes (default: the cores)", type=COUNT)
    )
    ray_address: str | None = field(
        default=None, metadata=option("HOST:PORT of a Ray cluster", type=non_empty("address"))
    )
    json: bool = field(
        default=False, metadata=option("print the summary rows as JSON", negatable=False)
    )
    quiet: bool = field(default=False, metadata=option("no progress bar", negatable=False))

    def swept(self, study: StudyDef) -> tuple[float, ...]:
        """The study's swept values (() for the policies study)."""
        name = SWEPT_FIELD.get(study.name)
        return tuple(getattr(self, name)) if name else ()

    def out_dir(self, study: StudyDef) -> Path:
        return self.out or default_out_dir(study.name)

    def options(self, study: StudyDef) -> StudyOptions:
        """The grid's inputs: the study's defaults where nothing was given."""
        fields = study_fields(study)
        base = FlightSpec(
            clock="virtual", time_limit_s=self.time_limit_s, weights=self.weights, pilot=self.pilot
        )
        given: dict[str, Any] = {"edge_profile": self.edge_profile}
        for name in ("v_max_m_s", "edge_cores", "device_profile"):
            if name in fields and getattr(self, name) is not None:
                given[name] = getattr(self, name)
        base = dataclasses.replace(base, **given)
        multi = study.name == "multi-drone"
        return StudyOptions(
            routes=self.routes,
            policies=(self.policies or study.default_policies) if "policies" in fields else (),
            seeds=self.seeds,
            values=() if study.name == "epsilon" else self.swept(study),
            traces=self.traces if "traces" in fields else (),
            allocators=self.allocators if multi else (),
            drones=self.drones if multi else (),
            command_laws=self.command_laws,
            base=base,
            action=self.action if "action" in fields else None,
        )

    def epsilons(self, study: StudyDef) -> tuple[float, ...]:
        return self.swept(study) if study.name == "epsilon" else ()


# study -> the field of its swept values
SWEPT_FIELD = {
    "latency": "latencies_s",
    "vmax": "v_max_values_m_s",
    "bandwidth": "bandwidths_mbit_s",
    "epsilon": "epsilons_rad",
    "multi-drone": "lambdas",
}


def study_fields(study: StudyDef) -> frozenset[str]:
    """The fields of :class:`StudySettings` that are options of this study."""
    skip = {f for name, f in SWEPT_FIELD.items() if name != study.name}
    if study.name == "latency":  # it fixes the policy, the action and the onboard profile
        skip |= {"policies", "action", "device_profile"}
    if study.name == "multi-drone":  # it sweeps lambda; each drone flies the a3d policy
        skip |= {"edge_cores", "action"}
    else:
        skip |= {"drones", "allocators"}
    if study.name == "vmax":
        skip.add("v_max_m_s")
    if not study.sweeps_traces:
        skip.add("traces")
    return frozenset(f.name for f in dataclasses.fields(StudySettings)) - skip


def check_grid(opts: StudyOptions) -> None:
    """Fail at once on a name that would fail every flight of the study: its routes,
    policies and traces (a flight that fails for other reasons is a failed row)."""
    from sim.traces.spec import resolve_trace
    from sim.world.route_io import load_route

    for route in opts.routes:
        load_route(route)
    for p in opts.policies:
        if p not in POLICY_NAMES:
            raise ConfigError(f"--policy: unknown policy {p!r}; known: {', '.join(POLICY_NAMES)}")
        if p == "fixed" and not opts.action:
            raise ConfigError("--policy fixed needs --action (e.g. 448/edge-q60)")
    if opts.action and "fixed" not in opts.policies:
        raise ConfigError(
            f"--action {opts.action} is the action of policy fixed, which this study does not "
            "fly (add --policy fixed, or drop --action)"
        )
    for trace in opts.traces:
        resolve_trace(trace)
