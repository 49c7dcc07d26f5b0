"""The numerical environment: contract, determinism, a hand-built step, the oracle bound."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from a3d.device_profile import EdgeProfile, OnboardProfile
from a3d.errors import ConfigError, InputError
from a3d.qon import windowed_qon
from a3d.scheduler.actions import ACTIONS, LOCAL_448, N_ACTIONS, Action
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.observation import OBS_DIM, Encoding, SchedulerObservation
from a3d.scheduler.policies import (
    DynamicPolicy,
    FixedPolicy,
    LocalPolicy,
    OffloadPolicy,
    Policy,
)
from onboard.core.edge_fallback import FallbackConfig
from sim.traces import BandwidthTrace, training_traces
from train.scheduler.drone_sim import DroneSim, SimConfig
from train.scheduler.env import EpisodeConfig, Reward, SchedulerEnv
from train.scheduler.evaluate import drone_for, run_episode, scenarios_for_trace, summarize
from train.scheduler.prediction_table import TRUTH_ACTION, PredictionTable
from train.scheduler.synthetic_table import make_synthetic_table


@pytest.fixture(scope="module")
def table() -> PredictionTable:
    return make_synthetic_table(seed=1, flights=3, duration_s=130.0)


@pytest.fixture(scope="module")
def traces() -> list[BandwidthTrace]:
    return training_traces(4)


def test_env_passes_sb3_check_env(table: PredictionTable, traces: list[BandwidthTrace]) -> None:
    encodings: tuple[Encoding, ...] = ("eie", "raw")
    rewards: tuple[Reward, ...] = ("qon", "latency")
    for encoding in encodings:
        for reward in rewards:
            check_env(SchedulerEnv(table, traces, encoding=encoding, reward=reward), warn=True)


def test_episode_is_100_s_of_5_s_steps(
    table: PredictionTable, traces: list[BandwidthTrace]
) -> None:
    env = SchedulerEnv(table, traces)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32
    flags = []
    for _ in range(20):
        obs, r, term, trunc, info = env.step(1)
        assert 0.0 <= r <= 1.0 and r == info["qon"]
        assert not term
        flags.append(trunc)
    assert flags == [False] * 19 + [True]


def _rollout(env: SchedulerEnv, seed: int) -> list[tuple[list[float], float]]:
    obs, _ = env.reset(seed=seed)
    out = []
    actions = np.random.default_rng(99).integers(0, N_ACTIONS, size=40)
    for a in actions:
        obs, r, _, trunc, _ = env.step(int(a))
        out.append((obs.tolist(), r))
        if trunc:
            obs, _ = env.reset()
    return out


def test_env_is_deterministic_for_a_seed(
    table: PredictionTable, traces: list[BandwidthTrace]
) -> None:
    a = _rollout(SchedulerEnv(table, traces), 7)
    b = _rollout(SchedulerEnv(table, traces), 7)
    c = _rollout(SchedulerEnv(table, traces), 8)
    assert a == b
    assert a != c


def _ramp_table() -> PredictionTable:
    """One 20 s flight at 10 fps. Truth is 0 rad until 12.5 s (frame 125 in the table),
    then rises by 0.03 rad a frame; every action predicts the truth of its own frame."""
    n = 200
    k = np.arange(n)
    truth = np.where(k < 125, 0.0, 0.03 * (k - 125))
    steer = np.repeat(truth[:, None], N_ACTIONS, axis=1)
    jpeg = np.zeros((n, N_ACTIONS))
    for a in ACTIONS:
        if a.offload:
            jpeg[:, a.index] = 12_500  # 0.1 Mbit
    return PredictionTable(
        fps=10.0,
        steering_rad=steer.astype(np.float16),
        collision_prob=np.zeros((n, N_ACTIONS), dtype=np.float16),
        jpeg_bytes=jpeg.astype(np.uint32),
        flight_start=np.array([0, n]),
        flight_route=("ramp",),
        flight_split=("eval",),
        flight_speed_m_s=(3.0,),
    )


def _round_latencies() -> LatencyModel:
    onboard = OnboardProfile("hand", {448: 0.5, 224: 0.25, 112: 0.1})
    edge = EdgeProfile("hand", (1.0, 2.0), {r: (0.05, 0.05) for r in (448, 224, 112)})
    return LatencyModel(onboard, edge, rtt_s=0.05)


def _hand_sim(table: PredictionTable, deadline_s: float | None = None) -> DroneSim:
    """Round latencies, and no complexity probe: the windows are worked out by hand."""
    cfg = SimConfig(
        _round_latencies(),
        fallback=FallbackConfig(offload_deadline_s=deadline_s),
        probe_complexity=False,
    )
    return DroneSim(table, cfg)


def test_qon_reward_on_a_hand_built_step() -> None:
    table = _ramp_table()
    sim = _hand_sim(table, deadline_s=1.0)
    one_mbit = BandwidthTrace("1M", [0.0], [1.0])
    # time 0 is frame 100: the window [0, 5) sees the ramp start at 2.5 s
    sim.reset(100, one_mbit, 0.0, warmup=False)
    r = sim.simulate(0.0, LOCAL_448.index, 0.0)
    # onboard 448: captures at 0, 0.5, ..., 4.0 s, each applied 0.5 s later; the one
    # captured at 4.5 s would land at 5.0 s, outside the window. Captures up to 2.0 s
    # meet a truth that has not moved; from 2.5 s the truth moved 5 frames x 0.03 = 0.15
    # rad > 0.13 by the time the decision lands.
    assert r.n_decisions == 9
    assert r.latencies_s == pytest.approx([0.5] * 9)
    assert r.errors_rad == pytest.approx([0.0] * 5 + [0.15] * 4, abs=2e-3)
    assert r.qon == pytest.approx(5 / 9)
    # the same window through the kernel's windowed QoN
    applied_at = np.arange(9) * 0.5 + 0.5
    truth_at = table.truth_rad[100 + np.round(applied_at * 10).astype(int)]
    pred = table.steering_rad[100 + np.arange(9) * 5, LOCAL_448.index]
    assert windowed_qon(applied_at, pred, truth_at, 0.0, 5.0)[0] == pytest.approx(r.qon)

    # offload 448/q95 at 1 Mbit/s: 0.1 Mbit takes 0.1 s, + 0.05 s round trip + 0.05 s
    # edge = 0.2 s; a truth step of 2 frames x 0.03 rad stays inside epsilon: QoN 1.
    edge = Action(448, True, 95).index
    r = sim.simulate(0.0, edge, 1.0)
    assert r.n_decisions == 24  # captures 0, 0.2, ..., 4.6 s
    assert r.latencies_s == pytest.approx([0.2] * 24)
    assert r.qon == 1.0 and r.fallbacks == 0
    # no edge cores: the edge answers an error once the JPEG is in (0.1 s + 0.05 s round
    # trip), then the same frame runs on board (0.5 s); the next decision takes the newest
    # frame, up to one frame (0.1 s) old
    r = sim.simulate(0.0, edge, 0.0)
    assert r.fallbacks == r.n_decisions == 7
    assert r.latencies_s[0] == pytest.approx(0.65)
    assert all(0.65 - 1e-9 <= x <= 0.75 + 1e-9 for x in r.latencies_s)


def test_dead_link_times_out_then_backs_off() -> None:
    table = _ramp_table()
    sim = _hand_sim(table, deadline_s=1.0)
    sim.reset(100, BandwidthTrace("dead", [0.0], [0.0]), 0.0, warmup=False)
    r = sim.simulate(0.0, Action(448, True, 95).index, 4.0)
    # two timeouts (1 s deadline + 0.5 s on board each), then the edge is skipped for 2 s
    # from the second timeout (at 2.5 s): three decisions on board at once; the attempt at
    # 4.5 s would land after the window
    assert r.latencies_s == pytest.approx([1.5, 1.5, 0.5, 0.5, 0.5])
    assert r.fallbacks == 5
    # the deadline defaults to the onboard latency at the resolution (onboard/io/executor.py)
    sim = _hand_sim(table)
    sim.reset(100, BandwidthTrace("dead", [0.0], [0.0]), 0.0, warmup=False)
    r = sim.simulate(0.0, Action(224, True, 60).index, 4.0)
    assert r.latencies_s[:2] == pytest.approx([0.5, 0.5])  # 0.25 s deadline + 0.25 s


def test_transfer_follows_the_trace_during_a_step() -> None:
    table = _ramp_table()
    sim = _hand_sim(table, deadline_s=10.0)
    # 0.1 Mbit/s for 0.5 s from the episode's start (5 s into the trace), then 1 Mbit/s:
    # the first 0.1 Mbit needs 0.05 Mbit by 0.5 s and 0.05 s more = 0.55 s of transfer
    tr = BandwidthTrace("step", [0.0, 5.0, 5.5], [1.0, 0.1, 1.0], period_s=1000.0)
    sim.reset(100, tr, 5.0, warmup=False)
    r = sim.simulate(0.0, Action(448, True, 95).index, 1.0)
    assert r.latencies_s[0] == pytest.approx(0.55 + 0.1)


def test_the_oracle_beats_every_policy_in_every_window_from_the_same_state(
    table: PredictionTable, traces: list[BandwidthTrace]
) -> None:
    cfg = SimConfig.default()
    sim = DroneSim(table, cfg)
    sizes = table.median_jpeg_bytes()
    policies: list[Policy] = [
        LocalPolicy(),
        OffloadPolicy(),
        DynamicPolicy(cfg.latency, sizes[(448, 95)]),
    ]
    policies += [FixedPolicy(a) for a in ACTIONS]

    class RandomPolicy:
        name = "random"

        def __init__(self) -> None:
            self.rng = np.random.default_rng(5)

        def act(self, observation: SchedulerObservation) -> Action:
            return ACTIONS[int(self.rng.integers(N_ACTIONS))]

    policies.append(RandomPolicy())
    for trace in traces[:2]:
        for cores in (0.0, 1.0, 4.0):
            for scen in scenarios_for_trace(table, trace, cfg, 100.0, cores)[:1]:
                for pol in policies[:: 1 if cores == 1.0 else 3]:
                    # Windows share what the drone knows (its bandwidth estimate): the
                    # oracle is the best action from the state the policy left.
                    sim.reset(scen.start_frame, scen.trace, scen.trace_offset_s)
                    for c in scen.cores:
                        _, best = sim.best_action(c)
                        r = sim.step(pol.act(sim.observation(c)).index, c)
                        assert best.qon >= r.qon - 1e-12, (pol.name, cores)


def test_eval_rows_have_the_cli_keys(table: PredictionTable, traces: list[BandwidthTrace]) -> None:
    cfg = SimConfig.default()
    sim = drone_for(table, cfg, LocalPolicy())  # Local ignores c: no complexity probe
    recs = [
        run_episode(sim, s, LocalPolicy(), "local")
        for s in scenarios_for_trace(table, traces[0], cfg)
    ]
    row = summarize(recs)
    assert set(row) == {
        "policy",
        "trace",
        "qon",
        "latency_ms_mean",
        "latency_ms_p95",
        "offload_ratio",
    }
    assert row["offload_ratio"] == 0.0
    # the onboard profile's 448 px latency plus the age of the newest frame (< 1/fps)
    local_ms = cfg.latency.local_s(448) * 1000
    assert local_ms <= row["latency_ms_mean"] <= local_ms + 1000 / table.fps


def test_latency_reward_is_minus_mean_latency(
    table: PredictionTable, traces: list[BandwidthTrace]
) -> None:
    env = SchedulerEnv(table, traces, reward="latency", episode=EpisodeConfig(zero_cores_prob=0))
    env.reset(seed=3)
    _, r, *_, info = env.step(LOCAL_448.index)
    assert r == pytest.approx(-info["latency_s_mean"])


def test_table_round_trip_and_validation(table: PredictionTable, tmp_path: Path) -> None:
    p = tmp_path / "t.npz"
    table.save(p)
    back = PredictionTable.load(p)
    assert np.array_equal(back.steering_rad, table.steering_rad)
    assert back.flight_split == table.flight_split and back.fps == table.fps
    assert np.array_equal(back.truth_rad, table.steering_rad[:, TRUTH_ACTION].astype(np.float64))
    with pytest.raises(ConfigError, match="no prediction table"):
        PredictionTable.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="not a prediction table"):
        PredictionTable.load(tmp_path / "junk.npz")
    with pytest.raises(ConfigError, match="flight_start"):
        PredictionTable(
            10.0,
            table.steering_rad,
            table.collision_prob,
            table.jpeg_bytes,
            np.array([0, 5]),
            ("a",),
            ("train",),
            (3.0,),
        )


def test_sim_rejects_windows_past_the_flight(table: PredictionTable) -> None:
    sim = DroneSim(table, SimConfig.default())
    _, hi = table.flight_frames(0)
    sim.reset(hi - 10, BandwidthTrace("c", [0.0], [1.0]), 0.0)
    with pytest.raises(InputError, match="runs past the recorded flight"):
        sim.step(0, 1.0)
    assert math.isfinite(sim.frames_left_s())


def test_shipped_table_serves_training_and_evaluation() -> None:
    from train.scheduler.defaults import load_table
    from train.scheduler.env import valid_starts

    t = load_table()
    assert t.meta.get("weights_trained") is True
    for split in ("train", "eval"):
        assert valid_starts(t, t.flights(split), 100.0, 5.0), split
    assert {"campus", "coastline"} <= {t.flight_route[f] for f in t.flights("eval")}
    assert not {t.flight_route[f] for f in t.flights("train")} & {"campus", "coastline"}


def test_the_drone_probes_when_idle_and_measures_its_own_bandwidth() -> None:
    table = _ramp_table()
    cfg = SimConfig(_round_latencies(), fallback=FallbackConfig(offload_deadline_s=1.0))
    sim = DroneSim(table, cfg)
    sim.reset(50, BandwidthTrace("1M", [0.0], [1.0]), 0.0, warmup=False)
    assert math.isnan(sim.observation(1.0).bandwidth_mbit_s)  # nothing measured yet
    r = sim.step(LOCAL_448.index, 1.0)
    # on board there is no idle time for the complexity probe: no decision waits, c unknown
    assert r.latencies_s == pytest.approx([0.5] * r.n_decisions) and not r.probed_complexity
    assert math.isnan(sim.observation(1.0).complexity)
    # ... and the background link probe gave the estimator a sample of the 1 Mbit/s link
    # (upload time over the round trip minus the edge's time: below the true rate)
    b = sim.observation(1.0).bandwidth_mbit_s
    assert r.bandwidth.samples == 1 and 0.5 < b < 1.0
    # offloading: every transfer is a sample; the estimate follows the link
    sim.step(Action(448, True, 95).index, 1.0)
    assert sim.observation(1.0).bandwidth_mbit_s == pytest.approx(b, rel=0.05)
    assert sim.last is not None and sim.last.bandwidth.samples > 10
    # ... and while it waits for the edge the drone probes c on the window's first frame
    assert sim.last.probed_complexity
    first = 50 + round(5.0 * table.fps)
    assert sim.observation(1.0).complexity == pytest.approx(table.complexity[first])


def test_the_drone_remembers_the_windows_before_as_the_runtime() -> None:
    """The sim keeps the onboard runtime's WindowMemory: the estimate at the window
    starts, the last window's action, decisions and returned transfers."""
    table = _ramp_table()
    cfg = SimConfig(_round_latencies(), fallback=FallbackConfig(offload_deadline_s=1.0))
    sim = DroneSim(table, cfg)
    sim.reset(50, BandwidthTrace("1M", [0.0], [1.0]), 0.0, warmup=False)
    first = sim.observation(1.0)
    assert first.last_action == -1 and first.bandwidth_history_mbit_s == ()
    r = sim.step(LOCAL_448.index, 1.0)
    obs = sim.observation(1.0)
    assert (obs.last_action, obs.last_decisions, obs.last_transfers) == (0, r.n_decisions, 1)
    assert math.isnan(obs.bandwidth_history_mbit_s[0])  # nothing was known at 0 s
    b = obs.bandwidth_mbit_s
    edge = Action(448, True, 95)
    r2 = sim.step(edge.index, 1.0)
    obs2 = sim.observation(1.0)
    assert obs2.bandwidth_history_mbit_s[0] == pytest.approx(b)
    assert obs2.last_action == edge.index and obs2.last_transfers == r2.bandwidth.samples - 1
    assert abs(obs2.link_age_s) < 1.0  # its last transfer came back around the boundary


def test_labels_are_every_action_from_the_same_state(
    table: PredictionTable, traces: list[BandwidthTrace]
) -> None:
    from train.scheduler.oracle_labels import Behaviour, collect, collect_parallel

    sim = SimConfig.default()
    lab = collect(table, traces, sim, 2, 0, Behaviour(oracle=1.0, random=0.0))
    assert lab.n == 2 * 20 and lab.qon.shape == lab.latency_s.shape == (40, N_ACTIONS)
    assert (lab.qon[np.arange(lab.n), lab.oracle] == lab.qon.max(axis=1)).all()
    assert (lab.obs_eie[:, 2:] == lab.obs_raw[:, 2:]).all()  # one state, two encodings
    assert ((lab.qon >= 0) & (lab.qon <= 1)).all() and (lab.latency_s > 0).all()
    # seeded jobs: the same rows whatever the number of processes
    beh = Behaviour(0.5, 0.3)
    one = collect_parallel(table, traces, sim, 2, 1, beh, workers=1, chunks=2)
    two = collect_parallel(table, traces, sim, 2, 1, beh, workers=2, chunks=2)
    assert np.array_equal(one.qon, two.qon) and np.array_equal(one.obs_eie, two.obs_eie)


def test_diagnostics_against_the_oracle_from_the_same_state(
    table: PredictionTable, traces: list[BandwidthTrace]
) -> None:
    from train.scheduler.compare import best_fixed, versus_fixed_markdown, window_diagnostics

    sim = SimConfig.default()
    local = window_diagnostics(table, traces[:1], LocalPolicy(), sim, 4.0, lambda n: "all")
    assert local["windows"] > 0 and 0.0 <= local["differ_share"] <= 1.0
    # the oracle is the best action from the drone's state: no window costs less than 0
    assert local["cost_per_window"] >= 0.0
    assert all(p["mean_cost"] >= 0.0 and p["policy"] == "448/onboard" for p in local["pairs"])
    assert local["levels"]["all"]["windows"] == local["windows"]
    res = {"fixed:448/onboard": 0.9, "fixed:448/edge-q60": 0.95, "a3d": 0.96, "oracle": 0.99}
    assert best_fixed(res) == ("fixed:448/edge-q60", 0.95)
    md = versus_fixed_markdown({"synthetic": {"4": res}}, ["a3d"])
    assert "| synthetic | 4 | 0.960 (+1.0) | 0.950 `448/edge-q60` | 0.990 |" in md
