"""The numpy policy runtime takes the same actions as the SB3 model it was exported from."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from a3d.scheduler.mlp import MLPPolicy
from a3d.scheduler.observation import OBS_DIM, observation_bounds
from sim.traces import training_traces
from train.scheduler.env import SchedulerEnv
from train.scheduler.policy_config import VARIANTS, PolicyTrainConfig
from train.scheduler.policy_export import export_policy
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.rl_training import _make_model, train
from train.scheduler.synthetic_table import make_synthetic_table


@pytest.fixture(scope="module")
def table() -> PredictionTable:
    return make_synthetic_table(seed=2, flights=3, duration_s=130.0)


def _states(env: SchedulerEnv, n: int) -> np.ndarray:
    """Observations the env really produces, plus random ones across the whole box."""
    obs, _ = env.reset(seed=0)
    seen = [obs]
    rng = np.random.default_rng(0)
    while len(seen) < n:
        obs, _, _, trunc, _ = env.step(int(rng.integers(12)))
        seen.append(obs)
        if trunc:
            obs, _ = env.reset()
    lo, hi = observation_bounds()
    box = rng.uniform(lo, hi, size=(n, OBS_DIM)).astype(np.float32)
    return np.concatenate([np.stack(seen), box])


@pytest.mark.parametrize("variant", ["a3d-a2c", "dqn-noeie", "dqn"])
def test_numpy_policy_matches_sb3(table: PredictionTable, variant: str, tmp_path: Path) -> None:
    v = VARIANTS[variant]
    traces = training_traces(2)

    def make() -> SchedulerEnv:
        return SchedulerEnv(table, traces, encoding=v.encoding, reward=v.reward)

    cfg = PolicyTrainConfig(variant, timesteps=600, n_envs=2, seed=3, dqn_learning_starts=100)
    model = _make_model(cfg, DummyVecEnv([make, make]))
    model.learn(600)
    exported = export_policy(model, variant, v.encoding)
    exported.save(tmp_path / "p.npz")
    pol = MLPPolicy.load(tmp_path / "p.npz")
    x = _states(SchedulerEnv(table, traces, encoding=v.encoding), 400)
    sb3, _ = model.predict(x, deterministic=True)
    assert np.array_equal(pol.act_batch(x), sb3)
    for row, a in zip(x[:50], sb3[:50], strict=True):
        assert pol.act_index(row) == a
    # the weights came across intact
    assert pol.activation == ("relu" if v.algo == "dqn" else "tanh")
    widths = [w.shape[1] for w, _ in pol.layers]
    assert widths == [128, 128, 12]


def test_train_writes_curve_policy_and_summary(table: PredictionTable, tmp_path: Path) -> None:
    cfg = PolicyTrainConfig("a3d-a2c", timesteps=400, n_envs=2, eval_every=200, seed=1)
    summary = train(cfg, table, training_traces(2), tmp_path)
    lines = (tmp_path / "curve.csv").read_text().splitlines()
    assert lines[0] == "timesteps,wall_s,episodes,train_qon,train_return,val_qon"
    assert len(lines) >= 3
    pol = MLPPolicy.load(tmp_path / "policy.npz")
    assert pol.meta["variant"] == "a3d-a2c" and pol.meta["timesteps"] == summary["timesteps"]
    assert json.loads((tmp_path / "summary.json").read_text())["algorithm"] == "A2C"
    assert (tmp_path / "model.zip").is_file()
    assert summary["cpu_s"] > 0 and summary["onboard_profile"] == "up_core"


def test_oracle_recipe_learns_from_labels_and_dagger(
    table: PredictionTable, tmp_path: Path
) -> None:
    """The shipped recipe, small: labelled episodes, a fit, one DAgger round."""
    cfg = PolicyTrainConfig("a3d", label_episodes=3, dagger_rounds=1, dagger_episodes=2, workers=1)
    summary = train(cfg, table, training_traces(2), tmp_path)
    lines = (tmp_path / "curve.csv").read_text().splitlines()
    assert lines[0] == (
        "round,timesteps,wall_s,val_regret,val_qon,val_qon_network,val_qon_baseline,margin"
    )
    assert len(lines) == 3
    steps = round(100.0 / 5.0)
    assert summary["timesteps"] == (3 + 2) * steps  # every labelled window is one row
    pol = MLPPolicy.load(tmp_path / "policy.npz")
    assert pol.meta["algorithm"] == "ORACLE" and pol.encoding == "eie"
    assert [w.shape[1] for w, _ in pol.layers] == [128, 128, 12]
    # the saved policy carries the cores baseline and the margin the recipe chose, and
    # that margin scored best on the validation scenarios
    assert pol.baseline is not None
    scores = {float(m): q for m, q in summary["baseline"]["validation_qon"].items()}
    assert pol.baseline.margin in scores
    assert scores[pol.baseline.margin] == max(scores.values())
    assert summary["final_val_qon"] == pytest.approx(scores[pol.baseline.margin])
