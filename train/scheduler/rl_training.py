"""Train the scheduler in the numerical environment (paper Sec. V-C, VIII-A).

Variants (the shipped policy, the paper's configuration and the comparisons); the state
is encoder v3's (:mod:`a3d.scheduler.observation`: c, d or theta, p, then b with its
history, s and the last window's outcome):

========== ====== ===== ========= ==================================================
name       method state reward    what for
========== ====== ===== ========= ==================================================
a3d        oracle c,d   QoN       the A3D scheduler (shipped)
a3d-noeie  oracle th,p  QoN       ablation without EIE
a3d-lat    oracle c,d   -latency  "A3D w/ Lat." (latency as the reward)
a3d-a2c    A2C    c,d   QoN       the paper's configuration (Table II's A2C)
dqn        DQN    c,d   QoN       A2C vs DQN
dqn-noeie  DQN    th,p  QoN       training curve of DQN without EIE
========== ====== ===== ========= ==================================================

``oracle``: a warm start from the oracle's full-information labels (every window flown
under all 12 actions from the drone's state, :mod:`train.scheduler.oracle_labels`), a regression of
each action's reward on the causal state, then DAgger rounds on the windows the fitted
policy reaches (:mod:`train.scheduler.warm_start`). A2C is the paper's best row of Table II:
RMSprop, learning rate 7e-4, gamma 0.99, actor [128, 128], critic [64, 64]. Training runs
on the training trace mixture and the table's training flights; the policy is scored on a
validation set (other synthetic seeds, the table's eval flights) every ``eval_every``
steps, or after every DAgger round - never on the held-out traces of ``a3d scheduler
eval``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from a3d.scheduler.mlp import MLPPolicy
from sim.traces.markov import load_model
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import DroneSim, SimConfig
from train.scheduler.env import EpisodeConfig, SchedulerEnv
from train.scheduler.evaluate import Scenario, run_episode, scenarios_for_trace
from train.scheduler.policy_config import VARIANTS, PolicyTrainConfig, Variant
from train.scheduler.prediction_table import PredictionTable

log = logging.getLogger(__name__)

VALIDATION_SEED_BASE = 500_000


def validation_traces(n: int = 8, duration_s: float = 300.0) -> list[BandwidthTrace]:
    """Synthetic traces for the training-time validation curve (not the eval set), link
    scales log-uniform from a nearly dead link (0.03) to a rich one (2.5)."""
    m = load_model()
    rng = np.random.default_rng(VALIDATION_SEED_BASE)
    return [
        m.generate(
            VALIDATION_SEED_BASE + i,
            duration_s,
            float(math.exp(rng.uniform(math.log(0.03), math.log(2.5)))),
            name=f"val_{i}",
        )
        for i in range(n)
    ]


def validation_scenarios(
    table: PredictionTable, traces: Sequence[BandwidthTrace], sim: SimConfig
) -> list[Scenario]:
    rng = np.random.default_rng(VALIDATION_SEED_BASE + 1)
    out = []
    for t in traces:
        for s in scenarios_for_trace(table, t, sim, 100.0, 4.0)[:3]:
            cores = tuple(float(c) for c in rng.choice([0.0, 1.0, 2.0, 4.0, 8.0], 20))
            out.append(Scenario(s.trace, s.start_frame, s.trace_offset_s, cores))
    return out


def _make_model(cfg: PolicyTrainConfig, vec_env: Any) -> Any:
    import torch
    from stable_baselines3 import A2C, DQN

    v = VARIANTS[cfg.variant]
    if v.algo == "a2c":
        return A2C(
            "MlpPolicy",
            vec_env,
            learning_rate=7e-4,
            gamma=0.99,
            n_steps=cfg.a2c_n_steps,
            ent_coef=cfg.a2c_ent_coef,
            normalize_advantage=cfg.a2c_normalize_advantage,
            gae_lambda=cfg.a2c_gae_lambda,
            use_rms_prop=True,  # RMSprop, as the paper
            policy_kwargs={"net_arch": {"pi": [128, 128], "vf": [64, 64]}},
            seed=cfg.seed,
            device="cpu",
            verbose=0,
        )
    return DQN(
        "MlpPolicy",
        vec_env,
        learning_rate=cfg.dqn_learning_rate,
        gamma=0.99,
        buffer_size=cfg.dqn_buffer_size,
        learning_starts=cfg.dqn_learning_starts,
        batch_size=64,
        train_freq=4,
        target_update_interval=2_000,
        exploration_fraction=cfg.dqn_exploration_fraction,
        exploration_final_eps=0.02,
        policy_kwargs={"net_arch": [128, 128], "optimizer_class": torch.optim.RMSprop},
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )


def train(
    cfg: PolicyTrainConfig,
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    out_dir: Path,
    sim: SimConfig | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    on_steps: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Train one variant; write ``policy.npz``, ``curve.csv`` and ``summary.json`` (and
    SB3's ``model.zip``) into ``out_dir``; return the summary. ``progress`` gets each
    validation row, ``on_steps`` the number of timesteps (A2C/DQN) or labelled windows
    (the oracle recipe) so far."""
    import torch

    torch.set_num_threads(1)
    v = VARIANTS[cfg.variant]
    # Train as the drone flies: it probes EIE's complexity only for a policy that uses it.
    sim_cfg = dataclasses.replace(sim or SimConfig.default(), probe_complexity=v.encoding == "eie")
    out_dir.mkdir(parents=True, exist_ok=True)
    val_sim = DroneSim(table, sim_cfg)
    val_scen = validation_scenarios(table, validation_traces(), sim_cfg)
    meta_base = {
        "variant": cfg.variant,
        "algorithm": v.algo.upper(),
        "encoding": v.encoding,
        "reward": v.reward,
        "seed": cfg.seed,
        "train_traces": len(traces),
        "table": table.meta.get("source", "synthetic" if table.meta.get("synthetic") else ""),
        # the computers it was trained for: on board it runs unchanged, but its choices
        # are tuned to these latencies
        "onboard_profile": sim_cfg.latency.onboard.name,
        "edge_profile": sim_cfg.latency.edge.name,
    }

    def validate(pol: MLPPolicy) -> float:
        return float(np.mean([run_episode(val_sim, s, pol, cfg.variant).qon for s in val_scen]))

    t_wall, t_cpu = time.monotonic(), cpu_seconds()
    if v.algo == "oracle":
        from train.scheduler.warm_start import train_from_oracle

        pol, rows, extra = train_from_oracle(
            cfg,
            v.encoding,
            v.reward,
            table,
            traces,
            sim_cfg,
            meta_base,
            validate,
            progress,
            on_steps=on_steps,
        )
    else:
        pol, rows, extra = _train_sb3(
            cfg, v, table, traces, sim_cfg, meta_base, validate, out_dir, progress, on_steps
        )
    wall, cpu = time.monotonic() - t_wall, cpu_seconds() - t_cpu
    final_val = validate(pol)
    with (out_dir / "curve.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = dict(
        meta_base,
        **extra,
        wall_s=round(wall, 1),
        cpu_s=round(cpu, 1),
        final_val_qon=final_val,
        config=asdict(cfg),
    )
    pol = MLPPolicy(cfg.variant, pol.layers, pol.activation, pol.encoding, summary, pol.baseline)
    pol.save(out_dir / "policy.npz")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    log.info("%s: %.0f s (%.0f s CPU), validation QoN %.3f", cfg.variant, wall, cpu, final_val)
    return summary


def cpu_seconds() -> float:
    """CPU seconds of this process and its finished children (the label workers)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _train_sb3(
    cfg: PolicyTrainConfig,
    v: Variant,
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    sim_cfg: SimConfig,
    meta_base: dict[str, Any],
    validate: Callable[[MLPPolicy], float],
    out_dir: Path,
    progress: Callable[[dict[str, Any]], None] | None,
    on_steps: Callable[[int], None] | None,
) -> tuple[MLPPolicy, list[dict[str, Any]], dict[str, Any]]:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from train.scheduler.policy_export import export_policy

    set_random_seed(cfg.seed)

    def make(i: int) -> Callable[[], SchedulerEnv]:
        def f() -> SchedulerEnv:
            env = SchedulerEnv(
                table, traces, sim_cfg, EpisodeConfig(), encoding=v.encoding, reward=v.reward
            )
            env.reset(seed=cfg.seed * 1000 + i)
            return env

        return f

    # with workers, the environments step in their own processes (all cores)
    fns: list[Callable[[], gym.Env[Any, Any]]] = [make(i) for i in range(cfg.n_envs)]
    vec = SubprocVecEnv(fns, start_method="fork") if cfg.workers > 1 else DummyVecEnv(fns)
    vec.seed(cfg.seed)
    model = _make_model(cfg, vec)
    rows: list[dict[str, Any]] = []
    t_start = time.monotonic()

    def current() -> MLPPolicy:
        return export_policy(model, cfg.variant, v.encoding, meta_base)

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.qon = np.zeros(cfg.n_envs)
            self.ret = np.zeros(cfg.n_envs)
            self.steps = np.zeros(cfg.n_envs)
            self.ep_qon: list[float] = []
            self.ep_ret: list[float] = []
            self.next_eval = 0

        def _on_step(self) -> bool:
            if on_steps is not None:
                on_steps(self.num_timesteps)
            infos = self.locals["infos"]
            rewards = self.locals["rewards"]
            dones = self.locals["dones"]
            for i, info in enumerate(infos):
                self.qon[i] += info["qon"]
                self.ret[i] += rewards[i]
                self.steps[i] += 1
                if dones[i]:
                    self.ep_qon.append(self.qon[i] / self.steps[i])
                    self.ep_ret.append(self.ret[i])
                    self.qon[i] = self.ret[i] = self.steps[i] = 0
            if self.num_timesteps >= self.next_eval:
                self.next_eval += cfg.eval_every
                row = {
                    "timesteps": self.num_timesteps,
                    "wall_s": round(time.monotonic() - t_start, 2),
                    "episodes": len(self.ep_qon),
                    "train_qon": float(np.mean(self.ep_qon[-100:])) if self.ep_qon else math.nan,
                    "train_return": float(np.mean(self.ep_ret[-100:])) if self.ep_ret else math.nan,
                    "val_qon": validate(current()),
                }
                rows.append(row)
                if progress:
                    progress(row)
            return True

    model.learn(total_timesteps=cfg.timesteps, callback=Curve())
    pol = current()
    rows.append(
        {
            "timesteps": model.num_timesteps,
            "wall_s": round(time.monotonic() - t_start, 2),
            "episodes": rows[-1]["episodes"] if rows else 0,
            "train_qon": rows[-1]["train_qon"] if rows else math.nan,
            "train_return": rows[-1]["train_return"] if rows else math.nan,
            "val_qon": validate(pol),
        }
    )
    model.save(out_dir / "model.zip")
    vec.close()
    return pol, rows, {"timesteps": int(model.num_timesteps)}
