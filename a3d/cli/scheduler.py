"""``a3d scheduler ...``: train and evaluate the neural scheduler, make bandwidth traces.

Heavy imports (torch, SB3, the simulator) happen inside the handlers so that
``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.options.types import (
    CORES,
    COUNT,
    COUNT_OR_ZERO,
    NON_NEGATIVE_S,
    POSITIVE,
    POSITIVE_S,
    SEED,
    add_aliased,
    count,
    input_dir,
    input_file,
    name_or_text_file,
    non_empty,
    output_file,
    output_path,
    parsed_by,
)

DEFAULT_OUT = Path("artifacts/scheduler")
EVAL_POLICIES = (
    "a3d",
    "a3d-noeie",
    "a3d-lat",
    "a3d-a2c",
    "dqn",
    "local",
    "offload",
    "dynamic",
    "oracle",
)


def _sim_options(p: argparse.ArgumentParser) -> None:
    from a3d.scheduler.latency import DEFAULT_EDGE_PROFILE, DEFAULT_ONBOARD_PROFILE, DEFAULT_RTT_S

    g = p.add_argument_group("simulated hardware")
    g.add_argument(
        "--table",
        type=input_file("prediction table"),
        help="prediction table .npz (default: the shipped one)",
    )
    g.add_argument(
        "--onboard-profile",
        default=DEFAULT_ONBOARD_PROFILE,
        type=name_or_text_file("onboard profile"),
        help="onboard device profile, name or file (the same default as a3d hil run's "
        "--onboard-profile: the computer the shipped policies were trained for)",
    )
    g.add_argument(
        "--edge-profile",
        default=DEFAULT_EDGE_PROFILE,
        type=name_or_text_file("edge profile"),
        help="edge device profile, name or file",
    )
    g.add_argument(
        "--rtt-s",
        type=NON_NEGATIVE_S,
        default=DEFAULT_RTT_S,
        help="drone-edge round trip besides the image transfer",
    )
    add_aliased(
        g,
        "--offload-deadline-s",
        ("--deadline-s",),
        type=POSITIVE_S,
        default=None,
        help="an offload later than this falls back to onboard (default: the onboard "
        "latency at the action's resolution, as the onboard executor)",
    )


def _policy_list(text: str) -> list[str]:
    """The old ``--policies a,b,c`` (a comma list): each name checked."""
    return [_eval_policy(n.strip()) for n in text.split(",") if n.strip()]


def _eval_policy(name: str) -> str:
    if name not in (*EVAL_POLICIES, "fixed"):
        raise argparse.ArgumentTypeError(
            f"unknown policy {name!r}; known: {', '.join(EVAL_POLICIES)}, fixed"
        )
    return name


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "scheduler",
        help="the neural scheduler: train, evaluate, bandwidth traces",
        description="Train and evaluate the DRL scheduler in the numerical environment.",
    )
    ssub = p.add_subparsers(dest="scheduler_command", metavar="COMMAND", required=True)

    tr = ssub.add_parser(
        "train",
        help="train a scheduler policy in the numerical environment",
        description=(
            "Train one variant (a3d: the oracle's labels, EIE, the QoN reward; a3d-noeie; "
            "a3d-lat: latency reward; a3d-a2c: the paper's A2C; dqn; dqn-noeie) on the "
            "training trace mixture. Writes the numpy policy, the training curve and a "
            "summary (and SB3's model) to OUT/VARIANT/."
        ),
    )
    tr.add_argument(
        "--variant",
        action="append",
        type=non_empty("variant"),
        help="a3d, a3d-noeie, a3d-lat, a3d-a2c, dqn, dqn-noeie, or 'all'; repeatable "
        "(default: a3d)",
    )
    tr.add_argument("--timesteps", type=COUNT, default=300_000, help="A2C/DQN steps")
    tr.add_argument("--envs", type=COUNT, default=8, help="vectorised environments")
    tr.add_argument("--seed", type=SEED, default=0, help="training seed")
    tr.add_argument(
        "--label-episodes",
        type=COUNT,
        help="oracle variants: labelled episodes before the first fit (default: TrainConfig's)",
    )
    tr.add_argument(
        "--dagger-rounds",
        type=COUNT_OR_ZERO,
        help="oracle variants: refits on the windows the policy reaches (default: TrainConfig's)",
    )
    tr.add_argument(
        "--dagger-episodes",
        type=COUNT,
        help="oracle variants: labelled episodes per DAgger round (default: TrainConfig's)",
    )
    tr.add_argument("--workers", type=COUNT, default=2, help="label collection processes")
    tr.add_argument(
        "--train-traces",
        type=COUNT,
        default=64,
        help="number of synthetic training traces",
    )
    tr.add_argument(
        "--real-traces",
        type=input_dir("real trace folder"),
        help="add the fit side of these real traces (every third in name order is held "
        "out and never used) at link scales 0.5, 1 and 2 to the synthetic ones",
    )
    add_aliased(
        tr,
        "--trace-dir",
        ("--traces",),
        type=input_dir("trace folder"),
        help="train on the traces in this folder instead of the mixture",
    )
    tr.add_argument(
        "--out",
        type=output_path("output folder", folder=True),
        default=DEFAULT_OUT,
        help="output folder",
    )
    tr.add_argument(
        "--install",
        action="store_true",
        help="also copy the numpy policy into the package (a3d/scheduler/data/)",
    )
    tr.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _sim_options(tr)
    tr.set_defaults(func=_train)

    ev = ssub.add_parser(
        "eval",
        help="QoN, latency and offload ratio of each policy on each trace",
        description=(
            "Fly every policy on the same scenarios of every trace (held-out flights of the "
            "prediction table, consecutive 100 s windows of the trace) and report per trace "
            "and policy the QoN, mean and p95 end-to-end latency and offloading ratio."
        ),
    )
    add_aliased(
        ev,
        "--trace-dir",
        ("--traces",),
        type=input_dir("trace folder"),
        help="folder of trace files (default: the shipped synthetic held-out set)",
    )
    ev.add_argument(
        "--policy",
        action="append",
        type=_eval_policy,
        help=f"a policy to evaluate; repeatable (default: all of {', '.join(EVAL_POLICIES)})",
    )
    ev.add_argument(
        "--policies", dest="policy", action="extend", type=_policy_list, help=argparse.SUPPRESS
    )
    ev.add_argument(
        "--policy-dir",
        type=input_dir("policy folder"),
        help="take trained policies from DIR/NAME/policy.npz (a train --out) instead of "
        "the shipped ones",
    )
    ev.add_argument(
        "--action",
        type=parsed_by(_parse_action, "action"),
        help="the action of the 'fixed' policy, e.g. 448/edge-q60 or 0..11",
    )
    ev.add_argument(
        "--edge-cores", type=CORES, default=4.0, help="lambda: the edge's cores for the drone"
    )
    ev.add_argument("--episode-s", type=POSITIVE_S, default=100.0, help="length of an episode")
    ev.add_argument("--json", action="store_true", help="print a JSON list of result rows")
    ev.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _sim_options(ev)
    ev.set_defaults(func=_eval)

    tc = ssub.add_parser(
        "traces",
        help="write synthetic traces or fit the trace generator",
        description="Synthetic bandwidth traces: write them, or fit their generator.",
    )
    tsub = tc.add_subparsers(dest="traces_command", metavar="COMMAND", required=True)
    sy = tsub.add_parser(
        "synth",
        help="write seeded synthetic traces (two-column format)",
        description="Write synthetic traces from the shipped HSDPA fit (or --model).",
    )
    sy.add_argument(
        "--out",
        type=output_path("trace folder", folder=True),
        required=True,
        help="folder to write into",
    )
    add_aliased(sy, "--count", ("-n",), type=COUNT, default=1, help="how many traces")
    sy.add_argument("--seed", type=SEED, default=0, help="first seed")
    sy.add_argument("--scale", type=POSITIVE, default=1.0, help="throughput factor")
    sy.add_argument("--duration-s", type=POSITIVE_S, default=300.0, help="length of each trace")
    sy.add_argument(
        "--model",
        type=input_file("trace model", text=True),
        help="a fitted model JSON (default: the shipped)",
    )
    sy.add_argument(
        "--heldout",
        action="store_true",
        help="write the evaluation's synthetic held-out set instead",
    )
    sy.set_defaults(func=_synth)
    fi = tsub.add_parser(
        "fit",
        help="fit the Markov-modulated generator to a folder of traces",
        description="Fit the generator to the traces in a folder (both formats).",
    )
    fi.add_argument("folder", type=input_dir("trace folder"), help="folder of trace files")
    fi.add_argument(
        "--out", type=output_file("model file"), required=True, help="model JSON to write"
    )
    fi.add_argument("--states", type=count(2), default=8, help="bandwidth states of the chain")
    fi.add_argument(
        "--hsdpa-split",
        action="store_true",
        help="fit on two thirds only, holding every third trace out (as the shipped fit)",
    )
    fi.set_defaults(func=_fit)


def _parse_action(text: str) -> Any:
    from a3d.scheduler.actions import Action

    return Action.parse(text)


def _sim(ns: argparse.Namespace) -> Any:
    from train.scheduler.defaults import sim_config

    return sim_config(ns.onboard_profile, ns.edge_profile, ns.rtt_s, ns.offload_deadline_s)


def _train(ns: argparse.Namespace) -> int:
    import shutil

    from a3d.progress import progress_bar
    from a3d.scheduler.mlp import SHIPPED_POLICIES, shipped_policy_path
    from sim.traces import load_trace_dir, training_mixture
    from train.scheduler.defaults import load_table
    from train.scheduler.rl_training import VARIANTS, TrainConfig, train

    asked = ns.variant or ["a3d"]
    variants = list(VARIANTS) if "all" in asked else list(dict.fromkeys(asked))
    for v in variants:
        if v not in VARIANTS:
            raise ConfigError(f"unknown variant {v!r}; known: {', '.join(VARIANTS)}, all")
    table = load_table(ns.table)
    if ns.trace_dir:
        traces = load_trace_dir(ns.trace_dir)
    else:
        real = load_trace_dir(ns.real_traces) if ns.real_traces else []
        traces = training_mixture(ns.train_traces, real)
    sim = _sim(ns)
    for v in variants:
        recipe = {
            k: getattr(ns, k)
            for k in ("label_episodes", "dagger_rounds", "dagger_episodes")
            if getattr(ns, k) is not None
        }
        cfg = TrainConfig(
            v, timesteps=ns.timesteps, n_envs=ns.envs, seed=ns.seed, workers=ns.workers, **recipe
        )
        out = ns.out / v
        total = cfg.progress_total
        print(f"training {v} on {len(traces)} traces -> {out}", flush=True)
        with progress_bar(total, f"train {v}", unit="step", quiet=ns.quiet) as bar:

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

            s = train(cfg, table, traces, out, sim, progress=show, on_steps=steps)
        print(
            f"{v}: {s['timesteps']} steps in {s['wall_s']:.0f} s ({s['cpu_s']:.0f} s CPU), "
            f"validation QoN {s['final_val_qon']:.3f}"
        )
        if ns.install:
            if v not in SHIPPED_POLICIES:
                print(f"  ({v} is not a shipped policy: not installed)")
                continue
            dest = shipped_policy_path(v)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(out / "policy.npz", dest)
            print(f"  installed {dest}")
    return 0


def _load_policies(
    names: list[str], ns: argparse.Namespace, table: Any, sim: Any
) -> dict[str, Any]:
    from a3d.scheduler.actions import Action
    from a3d.scheduler.mlp import SHIPPED_POLICIES, MLPPolicy
    from a3d.scheduler.policies import make_policy

    out: dict[str, Any] = {}
    sizes = table.median_jpeg_bytes()
    action = Action.parse(ns.action) if ns.action else None
    for n in names:
        if n == "oracle":
            out[n] = None
        elif n in SHIPPED_POLICIES and ns.policy_dir is not None:
            out[n] = MLPPolicy.load(ns.policy_dir / n / "policy.npz", n)
        else:
            out[n] = make_policy(n, latency=sim.latency, jpeg_sizes=sizes, action=action)
    return out


def _fmt_ms(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:.0f}"


def _eval(ns: argparse.Namespace) -> int:
    from a3d.progress import progress_bar
    from sim.traces import heldout_traces, load_model, load_trace_dir
    from train.scheduler.defaults import load_table
    from train.scheduler.evaluate import evaluate

    names = list(dict.fromkeys(ns.policy or EVAL_POLICIES))
    table = load_table(ns.table)
    sim = _sim(ns)
    traces = load_trace_dir(ns.trace_dir) if ns.trace_dir else heldout_traces()
    fitted = set(load_model().fitted_on)
    seen = [t.name for t in traces if t.name in fitted]
    policies = _load_policies(names, ns, table, sim)
    with progress_bar(None, "eval", unit="episode", quiet=ns.quiet) as bar:

        def episodes(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        rows, _ = evaluate(
            table, traces, policies, sim, ns.episode_s, ns.edge_cores, progress=episodes
        )
    if seen:
        print(
            f"note: {len(seen)} of these traces were used to fit the synthetic generator the "
            "shipped policies trained on (marked *); the other ones are held out",
            file=sys.stderr,
        )
    if ns.json:
        print(json.dumps(rows, indent=1))
        return 0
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
    return 0


def _synth(ns: argparse.Namespace) -> int:
    from sim.traces import heldout_traces, load_model, save_trace

    model = load_model(ns.model)
    ns.out.mkdir(parents=True, exist_ok=True)
    if ns.heldout:
        traces = heldout_traces(model)
    else:
        traces = [
            model.generate(ns.seed + i, ns.duration_s, ns.scale, name=f"synthetic_{ns.seed + i}")
            for i in range(ns.count)
        ]
    for t in traces:
        save_trace(t, ns.out / t.name)
        print(f"{ns.out / t.name}: {t.period_s:.0f} s, mean {t.mean_mbit_s():.2f} Mbit/s")
    return 0


def _fit(ns: argparse.Namespace) -> int:
    from sim.traces import fit_markov_model, hsdpa_split, load_trace_dir, save_model

    traces = load_trace_dir(ns.folder)
    if ns.hsdpa_split:
        fit, _ = hsdpa_split([t.name for t in traces])
        traces = [t for t in traces if t.name in fit]
    model = fit_markov_model(
        traces,
        ns.states,
        source=f"fitted by `a3d scheduler traces fit` on {len(traces)} traces of {ns.folder.name}",
    )
    save_model(model, ns.out)
    print(f"{ns.out}: {model.n_states} states fitted on {len(traces)} traces")
    return 0
