"""What ``a3d scheduler ...`` does with its settings (:mod:`train.scheduler.settings`):
train policies, evaluate them on traces, write and fit bandwidth traces. Heavy imports
(SB3, torch, the simulator) happen inside."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from a3d.errors import ConfigError
from train.scheduler.settings import (
    PolicyEvalSettings,
    PolicyTrainSettings,
    SimSettings,
    TraceFitSettings,
    TraceSynthSettings,
)


def train_policies(s: PolicyTrainSettings, hw: SimSettings) -> None:
    import shutil

    from a3d.progress import progress_bar
    from a3d.scheduler.mlp import SHIPPED_POLICIES, shipped_policy_path
    from sim.traces import load_trace_dir, training_mixture
    from train.scheduler.defaults import load_table
    from train.scheduler.policy_config import VARIANTS, PolicyTrainConfig
    from train.scheduler.rl_training import train

    variants = list(VARIANTS) if "all" in s.variants else list(dict.fromkeys(s.variants))
    for v in variants:
        if v not in VARIANTS:
            raise ConfigError(f"unknown variant {v!r}; known: {', '.join(VARIANTS)}, all")
    table = load_table(hw.table)
    if s.trace_dir:
        traces = load_trace_dir(s.trace_dir)
    else:
        real = load_trace_dir(s.real_traces) if s.real_traces else []
        traces = training_mixture(s.train_traces, real)
    sim = hw.sim_config()
    for v in variants:
        cfg = PolicyTrainConfig(
            v, timesteps=s.timesteps, n_envs=s.envs, seed=s.seed, workers=s.workers, **s.recipe()
        )
        out = s.out / v
        total = cfg.progress_total
        print(f"training {v} on {len(traces)} traces -> {out}", flush=True)
        with progress_bar(total, f"train {v}", unit="step", quiet=s.quiet) as bar:

            def steps(n: int, bar: Any = bar, total: int = total) -> None:
                bar.update(min(n, total) - bar.n)

            def show(row: dict[str, Any], v: str = v, bar: Any = bar) -> None:
                # No training QoN before the first episode has ended.
                tq = row.get("train_qon", math.nan)  # the oracle recipe has none
                train_qon = f"train QoN {tq:.3f}  " if math.isfinite(tq) else ""
                bar.set_postfix_str(f"{train_qon}validation QoN {row['val_qon']:.3f}")
                bar.write(
                    f"  {v} {row['timesteps']:>8d} steps {row['wall_s']:>7.1f} s  "
                    f"{train_qon}validation QoN {row['val_qon']:.3f}"
                )

            summary = train(cfg, table, traces, out, sim, progress=show, on_steps=steps)
        print(
            f"{v}: {summary['timesteps']} steps in {summary['wall_s']:.0f} s "
            f"({summary['cpu_s']:.0f} s CPU), validation QoN {summary['final_val_qon']:.3f}"
        )
        if s.install:
            if v not in SHIPPED_POLICIES:
                print(f"  ({v} is not a shipped policy: not installed)")
                continue
            dest = shipped_policy_path(v)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(out / "policy.npz", dest)
            print(f"  installed {dest}")


def load_policies(names: list[str], s: PolicyEvalSettings, table: Any, sim: Any) -> dict[str, Any]:
    """Each named policy: the oracle (None), a trained one from --policy-dir, or the
    shipped/baseline one."""
    from a3d.scheduler.actions import Action
    from a3d.scheduler.mlp import SHIPPED_POLICIES, MLPPolicy
    from a3d.scheduler.policies import make_policy

    out: dict[str, Any] = {}
    sizes = table.median_jpeg_bytes()
    action = Action.parse(s.action) if s.action else None
    for n in names:
        if n == "oracle":
            out[n] = None
        elif n in SHIPPED_POLICIES and s.policy_dir is not None:
            out[n] = MLPPolicy.load(s.policy_dir / n / "policy.npz", n)
        else:
            out[n] = make_policy(n, latency=sim.latency, jpeg_sizes=sizes, action=action)
    return out


def _fmt_ms(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:.0f}"


def evaluate_policies(s: PolicyEvalSettings, hw: SimSettings) -> None:
    from a3d.progress import progress_bar
    from sim.traces import heldout_traces, load_model, load_trace_dir
    from train.scheduler.defaults import load_table
    from train.scheduler.evaluate import evaluate

    names = list(dict.fromkeys(s.policies))
    table = load_table(hw.table)
    sim = hw.sim_config()
    traces = load_trace_dir(s.trace_dir) if s.trace_dir else heldout_traces()
    fitted = set(load_model().fitted_on)
    seen = [t.name for t in traces if t.name in fitted]
    policies = load_policies(names, s, table, sim)
    with progress_bar(None, "eval", unit="episode", quiet=s.quiet) as bar:

        def episodes(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        rows, _ = evaluate(
            table, traces, policies, sim, s.episode_s, s.edge_cores, progress=episodes
        )
    if seen:
        print(
            f"note: {len(seen)} of these traces were used to fit the synthetic generator the "
            "shipped policies trained on (marked *); the other ones are held out",
            file=sys.stderr,
        )
    if s.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'trace':<22} {'policy':<10} {'QoN':>6} {'lat ms':>7} {'p95 ms':>7} {'offload':>7}")
    for r in sorted(rows, key=lambda r: (r["trace"], names.index(r["policy"]))):
        mark = "*" if r["trace"] in fitted else ""
        print(
            f"{r['trace'] + mark:<22} {r['policy']:<10} {r['qon']:>6.3f} "
            f"{_fmt_ms(r['latency_ms_mean']):>7} {_fmt_ms(r['latency_ms_p95']):>7} "
            f"{r['offload_ratio']:>7.2f}"
        )
    print("\nmean over traces")
    for n in names:
        sel = [r for r in rows if r["policy"] == n]
        q = sum(r["qon"] for r in sel) / len(sel)
        lat = sum(r["latency_ms_mean"] for r in sel) / len(sel)
        off = sum(r["offload_ratio"] for r in sel) / len(sel)
        print(f"  {n:<10} QoN {q:.3f}  latency {_fmt_ms(lat):>5} ms  offload {off:.2f}")


def synth_traces(s: TraceSynthSettings) -> None:
    from sim.traces import heldout_traces, load_model, save_trace

    model = load_model(s.model)
    s.out.mkdir(parents=True, exist_ok=True)
    if s.heldout:
        traces = heldout_traces(model)
    else:
        traces = [
            model.generate(s.seed + i, s.duration_s, s.scale, name=f"synthetic_{s.seed + i}")
            for i in range(s.count)
        ]
    for t in traces:
        save_trace(t, s.out / t.name)
        print(f"{s.out / t.name}: {t.period_s:.0f} s, mean {t.mean_mbit_s():.2f} Mbit/s")


def fit_traces(s: TraceFitSettings) -> None:
    from sim.traces import fit_markov_model, hsdpa_split, load_trace_dir, save_model

    traces = load_trace_dir(s.folder)
    if s.hsdpa_split:
        fit, _ = hsdpa_split([t.name for t in traces])
        traces = [t for t in traces if t.name in fit]
    model = fit_markov_model(
        traces,
        s.states,
        source=f"fitted by `a3d scheduler traces fit` on {len(traces)} traces of {s.folder.name}",
    )
    save_model(model, s.out)
    print(f"{s.out}: {model.n_states} states fitted on {len(traces)} traces")
