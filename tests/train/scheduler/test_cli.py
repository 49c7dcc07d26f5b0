"""``a3d scheduler ...`` end to end on a small synthetic table (not the shipped one)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a3d.cli import main
from a3d.scheduler.mlp import MLPPolicy
from sim.traces import load_trace_dir
from train.scheduler.synthetic_table import make_synthetic_table


@pytest.fixture(scope="module")
def table_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("table") / "table.npz"
    make_synthetic_table(seed=4, flights=3, duration_s=130.0).save(p)
    return p


def test_eval_json_rows(table_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(
        [
            *("scheduler", "eval", "--table", str(table_path)),
            *("--policy", "local,dynamic,oracle", "--json"),
        ]
    )
    assert rc == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 3 * 8  # three policies on the eight held-out synthetic traces
    keys = {"policy", "trace", "qon", "latency_ms_mean", "latency_ms_p95", "offload_ratio"}
    assert all(set(r) == keys for r in rows)
    by = {(r["policy"], r["trace"]): r for r in rows}
    for (pol, trace), r in by.items():
        assert 0.0 <= r["qon"] <= by[("oracle", trace)]["qon"] + 1e-12, pol


def test_train_then_eval_a_trained_policy(
    table_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs"
    rc = main(
        [
            *("scheduler", "train", "--table", str(table_path), "--timesteps", "300"),
            *("--envs", "2", "--train-traces", "2", "--out", str(out)),
            *("--label-episodes", "2", "--dagger-rounds", "0", "--workers", "1"),
        ]
    )
    assert rc == 0
    assert MLPPolicy.load(out / "a3d" / "policy.npz").meta["variant"] == "a3d"
    capsys.readouterr()
    rc = main(
        [
            *("scheduler", "eval", "--table", str(table_path)),
            *("--policy", "a3d,local", "--policy-dir", str(out)),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "synth_b4_1" in text and "mean over traces" in text


def test_synth_traces_are_loadable(tmp_path: Path) -> None:
    assert main(["scheduler", "traces", "synth", "--out", str(tmp_path), "-n", "2"]) == 0
    traces = load_trace_dir(tmp_path)
    assert [t.name for t in traces] == ["synthetic_0", "synthetic_1"]
    assert main(["scheduler", "traces", "synth", "--out", str(tmp_path / "h"), "--heldout"]) == 0
    assert len(load_trace_dir(tmp_path / "h")) == 8


def test_user_errors_are_messages(
    table_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["scheduler", "eval", "--table", str(tmp_path / "none.npz")]) == 2
    assert "prediction table" in capsys.readouterr().err
    assert main(["scheduler", "eval", "--table", str(table_path), "--policy", "best"]) == 2
    assert "unknown policy 'best'" in capsys.readouterr().err
    bad = tmp_path / "traces"
    bad.mkdir()
    (bad / "t").write_text("0 1\n1 x\n")
    assert main(["scheduler", "eval", "--table", str(table_path), "--trace-dir", str(bad)]) == 2
    assert "t:2: throughput_mbit_s 'x' is not a number" in capsys.readouterr().err
