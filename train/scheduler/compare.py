"""A policy against every fixed action per edge size, what it chooses, and where it
differs from the oracle (the tables of ``docs/scheduler.md``).

* :func:`versus_fixed`: mean QoN over the traces of the 12 fixed actions, the oracle and
  the given policies at each edge size, on the same scenarios (:mod:`train.scheduler.evaluate`);
* :func:`action_shares`: a policy's share of each action per bandwidth level;
* :func:`window_diagnostics`: at every window the policy flies, the oracle's choice from
  the same state (what the drone could have had in that window) and what the difference
  cost, pooled by the pair (policy's action, oracle's action) and by bandwidth level.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from a3d.scheduler.actions import ACTIONS
from a3d.scheduler.policies import FixedPolicy, Policy
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import SimConfig
from train.scheduler.evaluate import EpisodeRecord, drone_for, evaluate, scenarios_for_trace
from train.scheduler.prediction_table import PredictionTable

Level = Callable[[str], str]  # a trace name -> its bandwidth level


def fixed_policies() -> dict[str, Policy | None]:
    return {f"fixed:{a.label}": FixedPolicy(a) for a in ACTIONS}


def versus_fixed(
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    policies: Mapping[str, Policy | None],
    sim: SimConfig,
    cores: Sequence[float],
    with_fixed: bool = True,
    workers: int = 1,
) -> dict[str, dict[str, float]]:
    """``{cores: {policy: mean QoN over the traces}}`` (cores as text, e.g. ``"4"``);
    ``oracle`` maps to None in ``policies``."""
    everyone = {**(fixed_policies() if with_fixed else {}), **policies}
    out: dict[str, dict[str, float]] = {}
    for c in cores:
        rows, _ = evaluate(table, traces, everyone, sim, edge_cores=c, workers=workers)
        out[f"{c:g}"] = {
            p: float(np.mean([r["qon"] for r in rows if r["policy"] == p])) for p in everyone
        }
    return out


def best_fixed(per_policy: Mapping[str, float]) -> tuple[str, float]:
    fixed = {k: v for k, v in per_policy.items() if k.startswith("fixed:")}
    name = max(fixed, key=lambda k: fixed[k])
    return name, fixed[name]


def action_shares(
    records: Mapping[tuple[str, str], Sequence[EpisodeRecord]], policy: str, level: Level
) -> dict[str, dict[str, float]]:
    """``{level: {action label: share of windows}}`` (only the actions it took)."""
    counts: dict[str, Counter[int]] = defaultdict(Counter)
    for (pol, trace), recs in records.items():
        if pol == policy:
            for r in recs:
                counts[level(trace)].update(s.action for s in r.steps)
    out = {}
    for lv, c in sorted(counts.items()):
        n = sum(c.values())
        out[lv] = {ACTIONS[a].label: round(k / n, 4) for a, k in sorted(c.items())}
    return out


def window_diagnostics(
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    policy: Policy,
    sim: SimConfig,
    edge_cores: float,
    level: Level,
    top: int = 8,
) -> dict[str, Any]:
    """Where the policy's choice differs from the oracle's from the same state, and what
    it cost (QoN points lost against the oracle's window), overall, per level and for
    the ``top`` costliest (policy, oracle) pairs."""
    drone = drone_for(table, sim, policy)
    pairs: dict[tuple[int, int], list[float]] = defaultdict(list)
    per_level: dict[str, list[tuple[bool, float]]] = defaultdict(list)
    for t in traces:
        for sc in scenarios_for_trace(table, t, sim, edge_cores=edge_cores):
            drone.reset(sc.start_frame, sc.trace, sc.trace_offset_s)
            for c in sc.cores:
                a = policy.act(drone.observation(c)).index
                o, best = drone.best_action(c)
                mine = best if a == o else drone.simulate(drone.t_s, a, c)
                cost = best.qon - mine.qon
                pairs[(a, o)].append(cost)
                per_level[level(t.name)].append((a != o, cost))
                drone.advance(mine)
    windows = sum(len(v) for v in pairs.values())
    differ = [c for (a, o), v in pairs.items() if a != o for c in v]
    ranked = sorted(
        ((a, o, v) for (a, o), v in pairs.items() if a != o), key=lambda x: -float(np.sum(x[2]))
    )
    return {
        "edge_cores": edge_cores,
        "windows": windows,
        "differ_share": len(differ) / windows,
        "cost_per_window": float(np.sum(differ) / windows),
        "levels": {
            lv: {
                "windows": len(v),
                "differ_share": float(np.mean([d for d, _ in v])),
                "cost_per_window": float(np.mean([c for _, c in v])),
            }
            for lv, v in sorted(per_level.items())
        },
        "pairs": [
            {
                "policy": ACTIONS[a].label,
                "oracle": ACTIONS[o].label,
                "windows": len(v),
                "mean_cost": float(np.mean(v)),
                "cost_per_window": float(np.sum(v) / windows),
            }
            for a, o, v in ranked[:top]
        ],
    }


def versus_fixed_markdown(
    table_by_set: Mapping[str, Mapping[str, Mapping[str, float]]], rows: Sequence[str]
) -> str:
    """Markdown: per trace set and edge size, each row policy, the best fixed action and
    the oracle (QoN; in brackets the gain over the best fixed, in QoN points)."""
    lines = ["| set | cores | " + " | ".join(rows) + " | best fixed | oracle |"]
    lines.append("|" + "---|" * (len(rows) + 4))
    for name, per_cores in table_by_set.items():
        for c, res in per_cores.items():
            bf, bq = best_fixed(res)
            cells = [f"{res[r]:.3f} ({(res[r] - bq) * 100:+.1f})" for r in rows if r in res]
            oracle = res.get("oracle", float("nan"))
            lines.append(
                f"| {name} | {c} | "
                + " | ".join(cells)
                + f" | {bq:.3f} `{bf.removeprefix('fixed:')}` | {oracle:.3f} |"
            )
    return "\n".join(lines)


def fingerprint(table: PredictionTable, traces: Sequence[BandwidthTrace], sim: SimConfig) -> str:
    """What the fixed actions' and the oracle's rows depend on (not the learned policies)."""
    import hashlib
    import json

    key = {
        "table": table.meta.get("weights_sha256", table.meta.get("source", "")),
        "frames": table.n_frames,
        "onboard": sim.latency.onboard.name,
        "edge": sim.latency.edge.name,
        "rtt_s": sim.latency.rtt_s,
        "fallback": repr(sim.fallback),
        "traces": [(t.name, round(t.mean_mbit_s(), 9), t.time_s.size) for t in traces],
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def cached_fixed_rows(
    cache: dict[str, Any],
    set_name: str,
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    sim: SimConfig,
    cores: Sequence[float],
    workers: int = 1,
) -> dict[str, dict[str, float]]:
    """The 12 fixed actions and the oracle per edge size, from ``cache`` when it was made
    on the same table, hardware and traces (else computed and stored in it)."""
    fp = fingerprint(table, traces, sim)
    entry = cache.get(set_name)
    have = entry["cores"] if isinstance(entry, dict) and entry.get("fingerprint") == fp else {}
    missing = [c for c in cores if f"{c:g}" not in have]
    if missing:
        have.update(versus_fixed(table, traces, {"oracle": None}, sim, missing, True, workers))
        cache[set_name] = {"fingerprint": fp, "cores": have}
    return {f"{c:g}": have[f"{c:g}"] for c in cores}


def versus_fixed_sets(
    table: PredictionTable,
    sets: Mapping[str, Sequence[BandwidthTrace]],
    policies: Mapping[str, Policy | None],
    sim: SimConfig,
    cache_path: Path,
    cores: Sequence[float],
    names: Sequence[str],
    workers: int = 1,
) -> dict[str, dict[str, dict[str, float]]]:
    """Per trace set and edge size: the policies ``names``, every fixed action and the
    oracle (those two from the cache file at ``cache_path`` when it still holds)."""
    import json

    cache = json.loads(cache_path.read_text()) if cache_path.is_file() else {}
    out: dict[str, dict[str, dict[str, float]]] = {}
    for set_name, traces in sets.items():
        fixed = cached_fixed_rows(cache, set_name, table, traces, sim, cores, workers)
        cache_path.write_text(json.dumps(cache, indent=1) + "\n")
        mine = versus_fixed(
            table, traces, {p: policies[p] for p in names}, sim, cores, False, workers
        )
        out[set_name] = {c: {**mine[c], **fixed[c]} for c in fixed}
    return out
