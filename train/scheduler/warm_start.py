"""The learned scheduler from the oracle's full-information labels
(:mod:`train.scheduler.oracle_labels`).

Two ways to learn from the oracle's per-window evaluation of all 12 actions:

* ``regress`` (the shipped ``a3d``): the network predicts every action's reward (QoN, or
  minus the latency for ``a3d-lat``) from the causal state, by least squares; its argmax
  is the action with the highest *expected* reward given what the drone knows;
* ``clone``: behaviour cloning of the oracle's choices (cross-entropy). The oracle
  chooses in hindsight, so its choice also harvests a window's luck; cloning learns the
  action most often best, which is not the one best on average.

Then rounds of DAgger: the drone flies the fitted policy (with some oracle and random
windows), the windows it reaches are labelled and added, and the network is refitted, so
that it learns the states its own choices lead to.

After every fit the policy gets a :class:`~a3d.scheduler.baseline.CoresBaseline` from
all labels so far (per band of edge cores, the best action on average) and the margin
of :data:`MARGINS` that scores best on the validation scenarios: the network only
overrides its band's action where it predicts more than that margin of gain (margin 0 is
the plain network, ``inf`` the baseline alone). The network's reward levels are fitted
to the training flights and do not carry over to others
(experiments/2026-12-24-scheduler-recipe-variants.md), so how far
to trust its departures is measured, not assumed.

The network is the paper's actor, [128, 128] with tanh, exported to the numpy runtime
(:class:`a3d.scheduler.mlp.MLPPolicy`: the argmax of the last layer).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from a3d.scheduler.actions import N_ACTIONS
from a3d.scheduler.baseline import fit_baseline
from a3d.scheduler.mlp import Layer, MLPPolicy
from a3d.scheduler.observation import OBS_DIM, Encoding
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import SimConfig
from train.scheduler.oracle_labels import Behaviour, WindowLabels, collect_parallel
from train.scheduler.prediction_table import PredictionTable

if TYPE_CHECKING:
    from train.scheduler.rl_training import TrainConfig

Objective = Literal["regress", "clone"]
Target = Literal["qon", "latency"]

#: Who flies the warm start's first labelled round: the oracle in half the windows and a
#: random action in a fifth, so the labels cover the states both reach.
FIRST_ROUND_BEHAVIOUR = Behaviour(oracle=0.5, random=0.2)
#: The margins (reward units: QoN) the recipe chooses from after every fit.
MARGINS: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.04, 0.08, math.inf)


@dataclass(frozen=True)
class FitConfig:
    objective: Objective = "regress"
    target: Target = "qon"
    hidden: tuple[int, ...] = (128, 128)
    epochs: int = 60
    batch: int = 256
    learning_rate: float = 1e-3
    weight_decay: float = 1e-5
    holdout: float = 0.1  # rows kept out to pick the best epoch
    seed: int = 0


def targets(labels: WindowLabels, target: Target) -> npt.NDArray[np.float32]:
    """Per row and action the reward to predict: QoN, or minus the latency (s)."""
    return labels.qon if target == "qon" else -labels.latency_s


def fit(
    labels: WindowLabels, encoding: Encoding, cfg: FitConfig, name: str, meta: dict[str, Any]
) -> tuple[MLPPolicy, dict[str, float]]:
    """Fit the network on ``labels``; returns the policy and fit statistics (the held-out
    rows' loss and the mean reward the argmax loses against the best action)."""
    import torch
    from torch import nn

    torch.manual_seed(cfg.seed)
    x_all = labels.obs_eie if encoding == "eie" else labels.obs_raw
    y_all = targets(labels, cfg.target)
    n = labels.n
    rng = np.random.default_rng([cfg.seed, 5])
    perm = rng.permutation(n)
    n_val = max(1, round(n * cfg.holdout))
    val, tr = perm[:n_val], perm[n_val:]
    x = torch.from_numpy(x_all)
    y = torch.from_numpy(np.ascontiguousarray(y_all, dtype=np.float32))
    best_a = torch.from_numpy(np.argmax(y_all, axis=1))
    dims = [OBS_DIM, *cfg.hidden, N_ACTIONS]
    mods: list[nn.Module] = []
    for i in range(len(dims) - 1):
        mods.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            mods.append(nn.Tanh())
    net = nn.Sequential(*mods)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    # a regression on rewards of order 0.01 apart: scale so the loss is of order one
    scale = float(np.std(y_all)) or 1.0

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        out = net(x[idx])
        if cfg.objective == "regress":
            return torch.mean(((out - y[idx]) / scale) ** 2)
        return nn.functional.cross_entropy(out, best_a[idx])

    def regret(idx: npt.NDArray[np.int64]) -> float:
        with torch.no_grad():
            pick = net(x[idx]).argmax(dim=1).numpy()
        yy = y_all[idx]
        return float(np.mean(yy.max(axis=1) - yy[np.arange(idx.size), pick]))

    best_state: dict[str, torch.Tensor] | None = None
    best_val = math.inf
    tr_t = torch.from_numpy(tr)
    val_t = torch.from_numpy(val)
    for _ in range(cfg.epochs):
        net.train()
        order = tr_t[torch.randperm(tr_t.numel())]
        for i in range(0, order.numel(), cfg.batch):
            opt.zero_grad()
            loss = loss_of(order[i : i + cfg.batch])
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
        net.eval()
        # the epoch whose greedy policy loses least on the held-out rows
        v = regret(val)
        if v < best_val:
            best_val = v
            best_state = {k: t.detach().clone() for k, t in net.state_dict().items()}
    assert best_state is not None
    net.load_state_dict(best_state)
    with torch.no_grad():
        val_loss = float(loss_of(val_t))
    layers: list[Layer] = [
        (
            m.weight.detach().numpy().astype(np.float32).T.copy(),
            m.bias.detach().numpy().astype(np.float32).copy(),
        )
        for m in net
        if isinstance(m, nn.Linear)
    ]
    stats = {
        "rows": float(n),
        "val_loss": val_loss,
        "val_regret": best_val,
        "train_regret": regret(tr),
    }
    return MLPPolicy(name, layers, "tanh", encoding, meta), stats


def choose_margin(
    pol: MLPPolicy,
    labels: WindowLabels,
    target: Target,
    validate: Callable[[MLPPolicy], float],
    margins: Sequence[float] = MARGINS,
) -> tuple[MLPPolicy, dict[float, float]]:
    """The policy with the cores baseline of ``labels`` and the margin whose validation
    score is highest (on a tie the larger: fewer departures from the baseline), and the
    score of every margin."""
    base = fit_baseline(targets(labels, target), labels.cores, 0.0)
    scores = {m: validate(pol.with_baseline(base.with_margin(m))) for m in margins}
    best = max(margins, key=lambda m: (scores[m], m))
    return pol.with_baseline(base.with_margin(best)), scores


def train_from_oracle(
    cfg: TrainConfig,
    encoding: Encoding,
    reward: Target,
    table: PredictionTable,
    traces: Sequence[BandwidthTrace],
    sim: SimConfig,
    meta: dict[str, Any],
    validate: Callable[[MLPPolicy], float],
    progress: Callable[[dict[str, Any]], None] | None = None,
    fit_cfg: FitConfig | None = None,
    on_steps: Callable[[int], None] | None = None,
) -> tuple[MLPPolicy, list[dict[str, Any]], dict[str, Any]]:
    """The warm start and its DAgger rounds (see the module docstring); returns the
    policy, one curve row per round and summary fields."""
    fc = fit_cfg or FitConfig(target=reward, seed=cfg.seed)
    t0 = time.monotonic()
    rows: list[dict[str, Any]] = []
    parts: list[WindowLabels] = []
    pol: MLPPolicy | None = None
    stats: dict[str, float] = {}
    scores: dict[float, float] = {}
    for rnd in range(cfg.dagger_rounds + 1):
        if pol is None:
            behaviour, episodes = FIRST_ROUND_BEHAVIOUR, cfg.label_episodes
        else:
            behaviour, episodes = Behaviour(0.1, 0.1, pol), cfg.dagger_episodes
        parts.append(
            collect_parallel(
                table, traces, sim, episodes, cfg.seed * 100 + rnd, behaviour, cfg.workers
            )
        )
        labels = WindowLabels.concat(parts)
        if on_steps is not None:
            on_steps(labels.n)
        net, stats = fit(labels, encoding, fc, cfg.variant, meta)
        # validation scores QoN: only a QoN-trained network's trust is chosen by it (the
        # latency variant keeps its plain argmax, margin 0)
        pol, scores = choose_margin(
            net, labels, reward, validate, MARGINS if reward == "qon" else (0.0,)
        )
        assert pol.baseline is not None
        row = {
            "round": rnd,
            "timesteps": labels.n,
            "wall_s": round(time.monotonic() - t0, 2),
            "val_regret": stats["val_regret"],
            "val_qon": scores[pol.baseline.margin],
            "val_qon_network": scores[0.0],
            "val_qon_baseline": scores.get(math.inf, math.nan),
            "margin": pol.baseline.margin,
        }
        rows.append(row)
        if progress:
            progress(row)
    assert pol is not None and pol.baseline is not None
    extra = {
        "timesteps": int(rows[-1]["timesteps"]),
        "fit": stats,
        "baseline": {
            "cores_upper": [str(c) for c in pol.baseline.cores_upper],  # JSON has no inf
            "actions": list(pol.baseline.actions),
            "margin": str(pol.baseline.margin),
            # the last round's validation QoN of every margin the recipe chose from
            "validation_qon": {str(m): v for m, v in scores.items()},
        },
    }
    return pol, rows, extra
