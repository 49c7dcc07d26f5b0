"""The pure parts of a study: grid expansion and keys, Student-t intervals, summaries."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import statistics
import subprocess
import sys
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import ConfigError
from sim.flight.spec import FlightSpec
from studies.grid import (
    KEY_HEX_DIGITS,
    STUDIES,
    StudyOptions,
    Trial,
    expand,
    flight_key,
    spec_dict,
    spec_from_dict,
)
from studies.report import StudyFacts, report_markdown, summary_csv
from studies.stats import bootstrap_mean_ci, mean_ci, t_cdf, t_ppf
from studies.summary import JSON_KEYS, over_routes, per_drone, summarise


def _opts(**kw: Any) -> StudyOptions:
    return StudyOptions(**kw)


# -- grid --------------------------------------------------------------------------------
def test_latency_grid_is_routes_x_latencies_x_seeds_at_448_onboard() -> None:
    trials = expand(
        STUDIES["latency"], _opts(routes=("campus", "coastline"), values=(0.1, 0.588), seeds=3)
    )
    assert len(trials) == 2 * 2 * 3
    assert {(t.route, t.x, t.seed) for t in trials} == {
        (r, x, s) for r in ("campus", "coastline") for x in (0.1, 0.588) for s in range(3)
    }
    for t in trials:
        assert t.spec.clock == "virtual" and t.spec.forced_latency_s == t.x
        assert (t.spec.policy, t.spec.action, t.spec.device_profile) == (
            "fixed",
            "448/onboard",
            f"const:{t.x:g}",
        )
        assert t.spec.seed == t.seed and t.x_name == "forced_latency_s"
    assert len({t.key for t in trials}) == len(trials)


def test_vmax_pools_traces_into_a_cell() -> None:
    trials = expand(
        STUDIES["vmax"],
        _opts(policies=("a3d", "local"), traces=("const:1", "const:2"), seeds=2),
    )
    assert len(trials) == 2 * 4 * 2 * 2  # policies x default v_max x traces x seeds
    cell = [t for t in trials if t.policy == "a3d" and t.x == 4.5]
    assert len(cell) == 4 and {t.spec.traces for t in cell} == {("const:1",), ("const:2",)}
    assert all(t.spec.v_max_m_s == t.x for t in trials)


def test_bandwidth_flies_constant_links_at_the_levels() -> None:
    trials = expand(STUDIES["bandwidth"], _opts(policies=("dynamic",), seeds=1))
    assert [t.spec.traces for t in trials] == [("const:2.3",), ("const:1.4",), ("const:0.6",),
                                               ("const:0.3",)]  # fmt: skip
    with pytest.raises(ConfigError, match="traces"):
        expand(STUDIES["bandwidth"], _opts(traces=("const:1",)))


def test_epsilon_flies_once_per_seed_whatever_the_epsilons() -> None:
    trials = expand(STUDIES["epsilon"], _opts(seeds=4))
    assert len(trials) == 4 and {t.x for t in trials} == {None}
    assert all(t.spec.policy == "a3d" for t in trials)


def test_multi_drone_grid_and_its_x() -> None:
    md = STUDIES["multi-drone"]
    trials = expand(md, _opts(values=(4.0, 8.0), drones=(2, 4), allocators=("a3d", "even"),
                              seeds=2))  # fmt: skip
    assert len(trials) == 2 * 2 * 2 * 2
    t = next(t for t in trials if t.policy == "even" and t.spec.drones == 2 and t.x == 8.0)
    assert (t.spec.allocator, t.spec.edge_cores, t.x_name) == ("even", 8.0, "edge_cores@drones=2")
    by_n = expand(md, _opts(values=(12.0,), drones=(1, 2, 4), allocators=("a3d",), seeds=1))
    assert [(t.x_name, t.x) for t in by_n] == [
        ("drones@edge_cores=12", float(n)) for n in (1, 2, 4)
    ]
    with pytest.raises(ConfigError, match="allocators"):
        expand(md, _opts(allocators=("best",)))


def test_grid_rejects_what_does_not_apply() -> None:
    with pytest.raises(ConfigError, match="no --policy"):
        expand(STUDIES["latency"], _opts(policies=("a3d",)))
    with pytest.raises(ConfigError, match="seeds"):
        expand(STUDIES["policies"], _opts(seeds=0))


def test_a_value_given_twice_is_one_flight() -> None:
    trials = expand(STUDIES["latency"], _opts(values=(0.2, 0.2), seeds=2))
    assert len(trials) == 2


def test_keys_are_stable_and_name_the_whole_spec() -> None:
    a = FlightSpec(clock="virtual", seed=1)
    assert flight_key(a) == flight_key(FlightSpec(clock="virtual", seed=1))
    assert flight_key(a) == flight_key(dataclasses.replace(a, log=None))
    assert flight_key(a) == flight_key(FlightSpec(clock="virtual", seed=1, log="x.mcap"))  # type: ignore[arg-type]
    changes = ({"seed": 2}, {"v_max_m_s": 4.5}, {"traces": ("const:1",)}, {"drones": 2})
    for change in (*changes, {"pilot": "label"}):
        assert flight_key(dataclasses.replace(a, **change)) != flight_key(a)  # type: ignore[arg-type]
    # a key is a hash of the spec's JSON: the JSON round trip gives the same spec and key
    d = json.loads(json.dumps(spec_dict(a)))
    assert spec_from_dict(d) == a and flight_key(spec_from_dict(d)) == flight_key(a)


def test_a_field_added_later_keeps_the_older_rows_keys() -> None:
    """A row written before --pilot existed has no pilot in its spec: same flight, same key."""
    a = FlightSpec(clock="virtual", seed=1, forced_latency_s=0.1)
    old = {k: v for k, v in spec_dict(a).items() if k != "pilot"}
    text = json.dumps(old, sort_keys=True, separators=(",", ":"))
    assert flight_key(a) == hashlib.sha256(text.encode()).hexdigest()[:KEY_HEX_DIGITS]
    assert flight_key(spec_from_dict(old)) == flight_key(a)


# -- statistics ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("df", "q975"), [(1, 12.7062), (2, 4.3027), (4, 2.7764), (9, 2.2622), (29, 2.0452)]
)
def test_t_quantiles_match_the_tables(df: int, q975: float) -> None:
    assert t_ppf(0.975, df) == pytest.approx(q975, abs=1e-4)
    assert t_ppf(0.025, df) == pytest.approx(-q975, abs=1e-4)


def test_t_tends_to_the_normal() -> None:
    assert t_ppf(0.975, 1e6) == pytest.approx(statistics.NormalDist().inv_cdf(0.975), abs=1e-4)


@given(st.floats(-50, 50), st.floats(0.5, 200))
@settings(max_examples=60, deadline=None)
def test_t_ppf_inverts_t_cdf(t: float, df: float) -> None:
    p = t_cdf(t, df)
    if 1e-9 < p < 1 - 1e-9:
        assert t_ppf(p, df) == pytest.approx(t, abs=1e-6 * max(1.0, abs(t)))


@given(st.lists(st.floats(0, 1500), min_size=2, max_size=30))
@settings(max_examples=60, deadline=None)
def test_interval_is_around_the_mean_and_t_wide(xs: list[float]) -> None:
    ci = mean_ci(xs)
    assert ci.n == len(xs) and ci.mean == pytest.approx(statistics.fmean(xs))
    half = t_ppf(0.975, len(xs) - 1) * statistics.stdev(xs) / math.sqrt(len(xs))
    assert ci.hi - ci.mean == pytest.approx(half, abs=1e-6)
    assert ci.lo <= ci.mean <= ci.hi


def test_interval_edge_cases() -> None:
    assert math.isnan(mean_ci([]).mean)
    one = mean_ci([3.0, math.nan])
    assert one.n == 1 and one.mean == 3.0 and math.isnan(one.lo)
    assert mean_ci([5.0, 5.0, 5.0]).lo == mean_ci([5.0, 5.0, 5.0]).hi == 5.0
    # the textbook example: 10 flights, sd 2, mean 100 -> 100 +- 2.262 * 2 / sqrt(10)
    xs = [100 + 2 * z for z in (-1.5, -1, -0.5, 0, 0, 0, 0, 0.5, 1, 1.5)]
    sd = statistics.stdev(xs)
    assert mean_ci(xs).hi == pytest.approx(100 + 2.2622 * sd / math.sqrt(10), abs=1e-3)


@given(st.lists(st.floats(0, 1), min_size=2, max_size=20), st.integers(0, 3))
@settings(max_examples=40, deadline=None)
def test_bootstrap_interval_holds_the_mean_within_the_samples(xs: list[float], seed: int) -> None:
    ci = bootstrap_mean_ci(xs, resamples=500, seed=seed)
    assert ci.n == len(xs) and ci.mean == pytest.approx(statistics.fmean(xs))
    assert min(xs) - 1e-12 <= ci.lo <= ci.hi <= max(xs) + 1e-12
    assert ci == bootstrap_mean_ci(xs, resamples=500, seed=seed)  # seeded: repeats


def test_bootstrap_over_few_routes_is_wide_and_over_equal_ones_is_a_point() -> None:
    # One route of ten flown on 8 of 10 seeds, one on 7, the rest on none: 100 flights
    # would give a Wilson interval of about 9-23%; over the routes it reaches 0.
    shares = [0.8, 0.7] + [0.0] * 8
    ci = bootstrap_mean_ci(shares)
    assert ci.mean == pytest.approx(0.15) and ci.lo == 0.0 and ci.hi > 0.3
    assert bootstrap_mean_ci([0.5] * 6) == bootstrap_mean_ci([0.5] * 6)
    assert bootstrap_mean_ci([0.5] * 6).lo == bootstrap_mean_ci([0.5] * 6).hi == 0.5
    assert math.isnan(bootstrap_mean_ci([0.3]).lo) and bootstrap_mean_ci([]).n == 0


# -- summaries -----------------------------------------------------------------------------
def _summary(distance: float, completed: bool, qon: float = 0.9, drones: int = 1) -> dict[str, Any]:
    s: dict[str, Any] = {
        "distance_m": distance,
        "completed": completed,
        "qon": qon,
        "latency_ms_p50": 200.0,
        "offload_ratio": 0.5,
        "drones": [],
    }
    if drones > 1:
        s["drones"] = [
            {"drone_id": f"d{i}", "trace": f"t{i}", "completed": completed and i == 0,
             "distance_m": distance, "qon": qon, "latency_ms_p50": 200.0}
            for i in range(drones)
        ]  # fmt: skip
    return s


def _rows(trials: list[Trial], sums: list[dict[str, Any] | None]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for t, s in zip(trials, sums, strict=True):
        if s is None:
            out[t.key] = {"key": t.key, "status": "failed", "error": "boom", "summary": None}
        elif s:
            out[t.key] = {"key": t.key, "status": "ok", "summary": s}
    return out


def test_summary_per_cell_counts_only_flown_flights() -> None:
    trials = expand(STUDIES["latency"], _opts(values=(0.1, 0.5), seeds=4))
    sums: list[dict[str, Any] | None] = [
        _summary(300, True), _summary(300, True), _summary(100, False), None,  # L = 0.1
        _summary(50, False), _summary(60, False), {}, {},  # L = 0.5: two not flown
    ]  # fmt: skip
    cells = summarise("latency", trials, _rows(trials, sums))
    assert [(c.x, c.n, c.failed, c.flights) for c in cells] == [(0.1, 3, 1, 4), (0.5, 2, 0, 4)]
    a, b = cells
    assert a.completed_frac == pytest.approx(2 / 3) and b.completed_frac == 0.0
    ci = mean_ci([300, 300, 100])
    assert (a.distance_m_mean, a.distance_m_ci95_lo, a.distance_m_ci95_hi) == (
        ci.mean,
        ci.lo,
        ci.hi,
    )
    row = a.json_row()
    assert tuple(row) == JSON_KEYS
    assert row["study"] == "latency" and row["policy"] == "fixed" and row["x"] == 0.1


def test_summary_rows_have_none_for_undefined() -> None:
    trials = expand(STUDIES["latency"], _opts(values=(0.1,), seeds=2))
    row = summarise("latency", trials, _rows(trials, [None, {}]))[0].json_row()
    assert row["n"] == 0 and row["distance_m_mean"] is None and row["completed_frac"] is None
    json.dumps(row, allow_nan=False)


def test_epsilon_cells_take_the_recomputed_qon() -> None:
    trials = expand(STUDIES["epsilon"], _opts(seeds=2))
    rows = _rows(trials, [_summary(100, False), _summary(200, True)])
    qon_at = {trials[0].key: {0.05: 0.5, 0.13: 0.9}, trials[1].key: {0.05: 0.7, 0.13: 1.0}}
    cells = summarise("epsilon", trials, rows, epsilons=(0.05, 0.13), qon_at=qon_at)
    assert [(c.x, c.qon_mean, c.distance_m_mean) for c in cells] == [
        (0.05, pytest.approx(0.6), 150.0),
        (0.13, pytest.approx(0.95), 150.0),
    ]


def test_multi_drone_completion_counts_drones_and_per_drone_cells() -> None:
    trials = expand(STUDIES["multi-drone"], _opts(values=(4.0,), allocators=("a3d",), seeds=2))
    rows = _rows(trials, [_summary(80, True, drones=4), _summary(40, True, drones=4)])
    (cell,) = summarise("multi-drone", trials, rows)
    assert cell.completed_frac == pytest.approx(2 / 8) and cell.distance_m_mean == 60.0
    drones = per_drone(trials, rows)
    assert [(d.drone_id, d.n, d.completed_frac) for d in drones] == [
        ("d0", 2, 1.0), ("d1", 2, 0.0), ("d2", 2, 0.0), ("d3", 2, 0.0)
    ]  # fmt: skip


def test_over_routes_weighs_each_route_the_same() -> None:
    opts = _opts(routes=("campus", "coastline", "r3"), values=(0.1, 0.5), seeds=2)
    trials = expand(STUDIES["latency"], opts)
    by_route = {"campus": [True, True], "coastline": [True, False], "r3": [False, False]}
    sums: list[dict[str, Any] | None] = [
        _summary(100, by_route[t.route][t.seed]) if t.x == 0.1 else _summary(10, False)
        for t in trials
    ]
    cells = summarise("latency", trials, _rows(trials, sums))
    sets = {r.x: r for r in over_routes(cells)}
    assert sets[0.1].routes == 3 and sets[0.1].flights == 6
    assert sets[0.1].completed_frac == pytest.approx(0.5)  # (1 + 0.5 + 0) / 3
    assert sets[0.1].routes_flown == 1 and sets[0.5].completed_frac == 0.0
    facts = StudyFacts("latency", "a3d study latency", 12, 12, 0, 0, {"Test CPU": 12}, 1, None,
                       None)  # fmt: skip
    md = report_markdown(facts, cells, route_sets=over_routes(cells))
    assert "| fixed | pursuit | 0.1 | 3 | 6 | 0.50 |" in md and "| 1 of 3 |" in md
    one_route = expand(STUDIES["latency"], _opts(values=(0.1,), seeds=2))
    one = summarise("latency", one_route, _rows(one_route, [_summary(1, True)] * 2))
    assert over_routes(one) == []


def test_report_and_csv_name_every_cell_and_failure() -> None:
    trials = expand(STUDIES["latency"], _opts(values=(0.1, 0.5), seeds=2))
    rows = _rows(trials, [_summary(300, True), None, _summary(50, False), _summary(70, False)])
    cells = summarise("latency", trials, rows)
    facts = StudyFacts("latency", "a3d study latency", 4, 3, 1, 0, {"Test CPU": 4}, 1, None,
                       "matplotlib is not installed")  # fmt: skip
    failed = [dict(rows[trials[1].key], route="campus", seed=1, x=0.1)]
    md = report_markdown(facts, cells, failures=failed)
    assert "| campus | fixed | pursuit | 0.1 | 1 |" in md
    assert "| campus | fixed | pursuit | 0.5 | 2 |" in md
    assert "Test CPU (4 flights)" in md and "boom" in md and "No figure" in md
    csv_text = summary_csv(cells)
    assert csv_text.splitlines()[0].startswith("study,route,policy,command_law,x_name,x,n,")
    assert len(csv_text.splitlines()) == 3


def test_the_cli_needs_neither_ray_nor_the_flight_to_start() -> None:
    code = (
        "import sys; from a3d.cli import build_parser; build_parser(); "
        "heavy = [m for m in ('ray', 'torch', 'matplotlib', 'sim.flight.virtual_flight') "
        "if m in sys.modules]; print(heavy); sys.exit(1 if heavy else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize(
    ("route", "label"),
    [("campus", "campus"), ("/work/looks/look-1000100.json", "look-1000100"), ("a.json", "a")],
)
def test_a_route_file_is_named_by_its_stem_on_figures(route: str, label: str) -> None:
    from studies.figure import route_label

    assert route_label(route) == label
