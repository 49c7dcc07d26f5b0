"""The scheduler kernel: action space, observation encodings, latency model, baselines."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.device_profile import load_edge_profile
from a3d.errors import ConfigError, InputError
from a3d.scheduler import (
    ACTIONS,
    LOCAL_448,
    N_ACTIONS,
    OFFLOAD_448_Q95,
    Action,
    DynamicPolicy,
    LatencyModel,
    MLPPolicy,
    Policy,
    SchedulerObservation,
    action_from_index,
    encode,
    make_policy,
    one_hot,
)
from a3d.scheduler.jpeg_sizes import jpeg_sizes_to_json, parse_jpeg_sizes
from a3d.scheduler.observation import (
    ENCODER_VERSION,
    FEATURE_NAMES,
    HISTORY_DEPTH,
    OBS_DIM,
    observation_bounds,
)


def test_twelve_actions_in_a_fixed_order() -> None:
    assert N_ACTIONS == 12
    assert [a.index for a in ACTIONS] == list(range(12))
    assert ACTIONS[0] == LOCAL_448 == Action(448, False)
    assert ACTIONS[1] == OFFLOAD_448_Q95 == Action(448, True, 95)
    assert ACTIONS[11] == Action(112, True, 10)
    assert len({a.label for a in ACTIONS}) == 12
    for a in ACTIONS:
        assert Action.parse(a.label) == a
        assert Action.parse(str(a.index)) == a
        assert Action.from_proto(a.to_proto(5, "x")) == a
        v = one_hot(a.index)
        assert v.sum() == 1.0 and v[a.index] == 1.0 and set(v.tolist()) <= {0.0, 1.0}
    assert ACTIONS[4].to_proto().jpeg_quality == 0  # 224 onboard: raw frame


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Action(300, False), "300 px is not one of"),
        (lambda: Action(448, True, 50), "JPEG quality in"),
        (lambda: Action(448, False, 95), "jpeg_quality must be 0"),
        (lambda: action_from_index(12), "outside 0..11"),
        (lambda: Action.parse("448/cloud"), "cannot parse action"),
    ],
)
def test_bad_actions_are_clear_errors(make: object, message: str) -> None:
    with pytest.raises(InputError, match=message):
        make()  # type: ignore[operator]


def test_feature_names_name_the_encoded_columns() -> None:
    obs = SchedulerObservation(
        0.1, 0.05, 2.0, 4.0, bandwidth_history_mbit_s=(3.0,), link_age_s=5.0, last_action=5
    )  # last window: 224 px on the edge at JPEG 95
    col = dict(zip(FEATURE_NAMES, encode(obs, "eie").tolist(), strict=True))
    assert col["complexity"] == pytest.approx(0.5)
    assert col["bandwidth"] == pytest.approx(math.log(2.0) / 2.0)
    assert col["bandwidth_prev1"] == pytest.approx(math.log(3.0) / 2.0)
    assert col["edge_cores"] == pytest.approx(math.log(5.0) / math.log(9.0))
    assert (col["last_location"], col["last_resolution"], col["last_quality"]) == pytest.approx(
        (1.0, 0.5, 0.95)
    )


def test_encodings() -> None:
    obs = SchedulerObservation(0.1, 0.05, 2.0, 4.0, -0.25, 0.3)
    eie = encode(obs, "eie")
    raw = encode(obs, "raw")
    assert eie.dtype == np.float32 and eie.shape == (OBS_DIM,)
    assert eie[:2].tolist() == pytest.approx([0.5, 0.25])
    assert raw[:2].tolist() == pytest.approx([-0.5, 0.3])
    assert eie[2] == raw[2] == pytest.approx(math.log(2.0) / 2.0)
    s_at = 3 + HISTORY_DEPTH
    assert eie[s_at] == pytest.approx(math.log(5.0) / math.log(9.0))  # 4 cores
    assert (eie[2:] == raw[2:]).all()  # both share everything after f0, f1
    lo, hi = observation_bounds()
    # unknown values: safe defaults, inside the bounds (a stale link, no window before)
    fresh = encode(SchedulerObservation(), "eie")
    floor = math.log(0.01) / 2.0
    assert fresh.tolist() == pytest.approx(
        [0.0, 0.0, floor, *[floor] * HISTORY_DEPTH, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    )
    huge = encode(SchedulerObservation(100.0, 100.0, 1e9, 1e9, 9.0, 9.0), "raw")
    for v in (fresh, huge):
        assert (v >= lo).all() and (v <= hi).all()
    with pytest.raises(InputError, match="unknown observation encoding"):
        encode(obs, "pixels")  # type: ignore[arg-type]
    known = dataclasses.replace(obs, link_age_s=1.0)  # NaN is never equal to itself
    assert SchedulerObservation.from_proto(known.to_proto(7)) == known


def test_the_memory_of_the_windows_before_is_encoded() -> None:
    """v3: the history, the estimate's age and the last window's outcome."""
    last = Action(224, True, 60)
    obs = SchedulerObservation(
        0.1,
        0.05,
        2.0,
        4.0,
        0.0,
        0.0,
        bandwidth_history_mbit_s=(1.0, math.e**2),
        link_age_s=2.5,
        last_action=last.index,
        last_decisions=64,
        last_transfers=0,
    )
    x = encode(obs, "eie")
    h = 3 + HISTORY_DEPTH
    assert x[3:h].tolist() == pytest.approx([0.0, 1.0])  # 1 and e^2 Mbit/s
    assert x[h + 1] == pytest.approx(0.5)  # half a tau old
    assert x[h + 2 : h + 5].tolist() == pytest.approx([1.0, 0.5, 0.6])  # edge, 224 px, q60
    assert x[h + 5 :].tolist() == pytest.approx([1.0, 0.0])
    # a longer history than the encoder reads is cut; a shorter one is unknown
    longer = encode(dataclasses.replace(obs, bandwidth_history_mbit_s=(1.0, 1.0, 9.0)), "eie")
    assert longer[3:h].tolist() == pytest.approx([0.0, 0.0])
    shorter = encode(dataclasses.replace(obs, bandwidth_history_mbit_s=(1.0,)), "eie")
    assert shorter[4] == pytest.approx(math.log(0.01) / 2.0)
    assert SchedulerObservation.from_proto(obs.to_proto(3)) == obs


def test_latency_model() -> None:
    m = LatencyModel.default()
    assert m.local_s(448) == pytest.approx(0.588)  # the default: the UP Core of the PX4 Vision
    edge = load_edge_profile("paper_workstation")
    assert m.edge_compute_s(448, 4.0) == pytest.approx(edge.latency(448, 4.0))
    # below the profile's smallest core count the CPU quota throttles: 1 / cores
    assert m.edge_compute_s(448, 0.25) == pytest.approx(edge.latency(448, 0.5) * 2)
    assert math.isinf(m.edge_compute_s(448, 0.0))
    # 40 kB at 1 Mbit/s = 0.32 s, + round trip + edge
    assert m.offload_s(224, 40_000, 1.0, 2.0) == pytest.approx(
        m.rtt_s + 0.32 + edge.latency(224, 2.0)
    )
    assert math.isinf(m.transmit_s(1000, 0.0))
    assert m.expected_s(LOCAL_448, 40_000, 0.0, 0.0) == m.local_s(448)
    with pytest.raises(ConfigError):
        LatencyModel(m.onboard, m.edge, rtt_s=-1.0)


def test_dynamic_picks_the_faster_location() -> None:
    m = LatencyModel.default()
    dyn = DynamicPolicy(m, 40_000)
    assert isinstance(dyn, Policy)
    rich = SchedulerObservation(bandwidth_mbit_s=5.0, edge_cores=4.0)
    poor = SchedulerObservation(bandwidth_mbit_s=0.3, edge_cores=4.0)
    starved = SchedulerObservation(bandwidth_mbit_s=5.0, edge_cores=0.0)
    assert dyn.act(rich) == OFFLOAD_448_Q95  # 0.05 + 0.064 + 0.074 s < 0.588 s (UP Core)
    assert dyn.act(poor) == LOCAL_448  # 1.07 s of transfer alone
    assert dyn.act(starved) == LOCAL_448
    assert dyn.act(SchedulerObservation()) == LOCAL_448  # nothing measured yet
    local, edge = dyn.expected_latencies_s(rich)
    assert local == pytest.approx(0.588) and edge == pytest.approx(
        m.rtt_s + 40_000 * 8e-6 / 5.0 + m.edge_compute_s(448, 4.0)
    )


def test_policy_registry() -> None:
    sizes = {(r, q): 1000.0 * r / 112 for r in (448, 224, 112) for q in (95, 60, 10)}
    assert make_policy("local").act(SchedulerObservation()) == LOCAL_448
    assert make_policy("offload").act(SchedulerObservation()) == OFFLOAD_448_Q95
    assert make_policy("dynamic", jpeg_sizes=sizes).name == "dynamic"
    fixed = make_policy("fixed", action=Action(224, True, 60))
    assert fixed.act(SchedulerObservation()) == Action(224, True, 60)
    with pytest.raises(ConfigError, match="needs an action"):
        make_policy("fixed")
    with pytest.raises(ConfigError, match="unknown scheduler policy 'best'"):
        make_policy("best")


def test_jpeg_size_table_format() -> None:
    sizes = {(r, q): float(r * q) for r in (448, 224, 112) for q in (95, 60, 10)}
    assert parse_jpeg_sizes(jpeg_sizes_to_json(sizes, "test"), "x") == sizes
    with pytest.raises(ConfigError, match="no median size for 448 px at JPEG 95"):
        parse_jpeg_sizes({"median_bytes": {}}, "x")


def _random_policy(encoding: str, activation: str, seed: int = 0) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    dims = [OBS_DIM, 128, 128, 12]
    layers = [
        (
            rng.normal(size=(a, b)).astype(np.float32) / math.sqrt(a),
            rng.normal(size=b).astype(np.float32),
        )
        for a, b in itertools.pairwise(dims)
    ]
    return MLPPolicy("test", layers, activation, encoding, {"note": "random"})  # type: ignore[arg-type]


def test_mlp_policy_file_round_trip(tmp_path: Path) -> None:
    pol = _random_policy("raw", "relu")
    pol.save(tmp_path / "p.npz")
    back = MLPPolicy.load(tmp_path / "p.npz")
    assert back.name == "p" and back.encoding == "raw" and back.activation == "relu"
    assert back.meta == {"note": "random"}
    x = np.random.default_rng(1).uniform(-3, 3, size=(200, OBS_DIM)).astype(np.float32)
    assert np.array_equal(back.act_batch(x), pol.act_batch(x))
    assert np.array_equal(back.outputs(x), pol.outputs(x))
    # single observations go through the same encoder as the environment's
    obs = SchedulerObservation(0.1, 0.02, 1.5, 2.0, 0.1, 0.2)
    assert back.act(obs) == ACTIONS[pol.act_index(encode(obs, "raw"))]


@settings(max_examples=60, deadline=None)
@given(
    activation=st.sampled_from(["tanh", "relu"]),
    seed=st.integers(0, 2**16),
    scale=st.floats(1e-3, 1e3),
)
def test_the_in_place_decision_is_the_batch_forward(
    activation: str, seed: int, scale: float
) -> None:
    """``act_index`` (one observation, bias folded into preallocated buffers) is what
    every harness calls a decision; ``outputs`` / ``act_batch`` is the plain forward."""
    pol = _random_policy("eie", activation)
    x = (np.random.default_rng(seed).normal(size=(8, OBS_DIM)) * scale).astype(np.float32)
    want = pol.outputs(x)
    for row, logits in zip(x, want, strict=True):
        got = pol.act_index(row)
        # float32 rounding of sums in another order, relative to the largest logit
        tol = 1e-5 * (1.0 + float(np.abs(logits).max()))
        np.testing.assert_allclose(pol._out[-1], logits, rtol=0, atol=tol)
        top2 = np.sort(logits)[-2:]
        if top2[1] - top2[0] > 2 * tol:  # not a tie within rounding
            assert got == int(np.argmax(logits))
    # the buffers are per policy object: another one gives the same answer
    assert pol.act_index(x[0]) == _random_policy("eie", activation).act_index(x[0])


def test_a_policy_sent_to_another_process_decides_the_same() -> None:
    """Pickled (a worker pool, deepcopy), the in-place buffers are rebuilt: a copy of
    the views would leave every layer after the first reading its stale buffer."""
    import copy
    import pickle

    pol = _random_policy("eie", "tanh")
    x = np.random.default_rng(2).normal(size=(64, OBS_DIM)).astype(np.float32)
    want = pol.outputs(x)
    for other in (pickle.loads(pickle.dumps(pol)), copy.deepcopy(pol)):
        for row, logits in zip(x, want, strict=True):
            other.act_index(row)
            np.testing.assert_allclose(other._out[-1], logits, rtol=0, atol=1e-4)
        assert (other.name, other.encoding, other.meta) == (pol.name, pol.encoding, pol.meta)


def test_mlp_policy_rejects_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="layer 0 has shape"):
        MLPPolicy("x", [(np.zeros((3, 12), np.float32), np.zeros(12, np.float32))], "tanh", "eie")
    with pytest.raises(ConfigError, match="6 outputs"):
        MLPPolicy(
            "x", [(np.zeros((OBS_DIM, 6), np.float32), np.zeros(6, np.float32))], "tanh", "eie"
        )
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(ConfigError, match="cannot read policy file"):
        MLPPolicy.load(tmp_path / "bad.npz")
    pol = _random_policy("eie", "tanh")
    pol.save(tmp_path / "old.npz")
    with np.load(tmp_path / "old.npz") as z:
        arrays = dict(z.items())
    arrays["encoder_version"] = np.array(ENCODER_VERSION + 1)
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.raises(ConfigError, match="retrain it"):
        MLPPolicy.load(tmp_path / "old.npz")


def test_shipped_policies_load_and_act() -> None:
    from a3d.scheduler.mlp import SHIPPED_POLICIES, load_shipped_policy

    obs = SchedulerObservation(0.08, 0.03, 1.2, 4.0, 0.05, 0.1)
    for name in SHIPPED_POLICIES:
        pol = load_shipped_policy(name)
        assert pol.meta["variant"] == name and pol.meta["timesteps"] > 0
        assert pol.act(obs) in ACTIONS
        assert make_policy(name).name == name
    # the dynamic baseline's expected JPEG size comes from the shipped measurements
    dyn = make_policy("dynamic")
    assert isinstance(dyn, DynamicPolicy) and 10_000 < dyn.jpeg_bytes < 200_000
