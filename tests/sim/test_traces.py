"""Bandwidth traces: both file formats, bad lines, transfer integration, the generator."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import InputError
from sim.traces import (
    BandwidthTrace,
    fit_markov_model,
    heldout_traces,
    hsdpa_heldout,
    hsdpa_split,
    load_model,
    load_trace,
    load_trace_dir,
    save_trace,
    training_traces,
)
from tests.shared_data import hsdpa_dir

HSDPA = hsdpa_dir() or Path("../shared/data/hsdpa")
needs_hsdpa = pytest.mark.skipif(
    hsdpa_dir() is None, reason="the shared HSDPA traces are not here (set A3D_SHARED_DIR)"
)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_two_column_format(tmp_path: Path) -> None:
    p = _write(tmp_path, "t1", "# a comment\n0.0 2.0\n\n1.5\t4.0  # trailing comment\n3.0 1.0\n")
    tr = load_trace(p)
    assert tr.name == "t1"
    assert tr.time_s.tolist() == [0.0, 1.5, 3.0]
    assert tr.throughput_mbit_s.tolist() == [2.0, 4.0, 1.0]
    assert tr.period_s == pytest.approx(4.5)  # the last sample holds for the median interval
    assert tr.rate_at(1.49) == 2.0 and tr.rate_at(1.5) == 4.0 and tr.rate_at(4.6) == 2.0


def test_report_log_format(tmp_path: Path) -> None:
    # unix_s monotonic_ms lat lon bytes_since_last ms_since_last
    p = _write(
        tmp_path,
        "report.2011-01-04_0820CET.log",
        "1294125628 1294125628542 59.851 10.657 125000 1000\n"
        "1294125629 1294125629542 59.852 10.658 250000 1000\n"
        "1294125631 1294125631042 59.853 10.659 93750 1500\n",
    )
    tr = load_trace(p)
    assert tr.time_s.tolist() == pytest.approx([0.0, 1.0, 2.5])
    # 8 * bytes / ms / 1000 Mbit/s
    assert tr.throughput_mbit_s.tolist() == pytest.approx([1.0, 2.0, 0.5])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0 1.0\n1 abc\n", r"t:2: throughput_mbit_s 'abc' is not a number"),
        ("0 1.0\n1 2.0 3.0\n", r"t:2: expected 2 columns"),
        ("0 1.0\n2 1.0\n1 1.0\n", r"t:3: time 1.0 s is before the previous 2.0 s"),
        ("0 1.0\n1 -2\n", r"t:2: negative throughput"),
        ("0 1.0\n1 nan\n", r"t:2: throughput_mbit_s is nan"),
        ("# only a comment\n\n", r"t: no samples"),
        ("0 1 2\n", r"t:1: 3 columns; a trace has 2"),
        ("1 1000 0 0 10 100\n1 2000 0 0 10\n", r"t:2: expected 6 columns"),
        ("1 1000 0 0 10 100\n1 900 0 0 10 100\n", r"t:2: monotonic time 900 ms is before"),
        ("1 1000 0 0 10 100\n1 2000 0 0 10 0\n", r"t:2: ms_since_last must be > 0"),
        ("1 1000 0 0 -1 100\n", r"t:1: negative byte count"),
    ],
)
def test_bad_lines_name_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    p = _write(tmp_path, "t", text)
    with pytest.raises(InputError, match=message):
        load_trace(p)


def test_binary_file_is_a_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "blob"
    p.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match="not a text trace file"):
        load_trace(p)


def test_trace_dir_skips_docs(tmp_path: Path) -> None:
    _write(tmp_path, "README.md", "# not a trace\n")
    _write(tmp_path, "LICENSE.txt", "MIT\n")
    _write(tmp_path, "b", "0 1\n1 2\n")
    _write(tmp_path, "a", "0 3\n")
    assert [t.name for t in load_trace_dir(tmp_path)] == ["a", "b"]
    with pytest.raises(InputError, match="does not exist"):
        load_trace_dir(tmp_path / "missing")


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    tr = BandwidthTrace("x", [0.0, 0.7, 2.0], [1.25, 0.5, 3.0])
    save_trace(tr, tmp_path / "x")
    back = load_trace(tmp_path / "x")
    assert back.time_s.tolist() == pytest.approx(tr.time_s.tolist())
    assert back.throughput_mbit_s.tolist() == pytest.approx(tr.throughput_mbit_s.tolist())
    assert back.period_s == pytest.approx(tr.period_s)


def test_transfer_integrates_over_changing_bandwidth() -> None:
    # 1 Mbit/s on [0, 2), 3 Mbit/s on [2, 4), then it loops
    tr = BandwidthTrace("h", [0.0, 2.0], [1.0, 3.0], period_s=4.0)
    assert tr.mean_mbit_s() == pytest.approx(2.0)
    # from t=1: 1 Mbit by t=2, then 3 Mbit more at 3 Mbit/s -> t=3
    assert tr.transfer_end(1.0, 4.0) == pytest.approx(3.0)
    # across the loop: from t=3, 3 Mbit by t=4, then 1 Mbit at 1 Mbit/s -> t=5
    assert tr.transfer_end(3.0, 4.0) == pytest.approx(5.0)
    assert tr.transfer_end(7.5, 0.0) == 7.5
    assert tr.mean_between(1.0, 3.0) == pytest.approx(2.0)


def test_zero_bandwidth_never_delivers() -> None:
    dead = BandwidthTrace("dead", [0.0], [0.0])
    assert math.isinf(dead.transfer_end(0.0, 0.1))
    gap = BandwidthTrace("gap", [0.0, 1.0], [0.0, 2.0], period_s=2.0)
    assert gap.transfer_end(0.0, 1.0) == pytest.approx(1.5)  # waits out the dead second


@settings(max_examples=200, deadline=None)
@given(
    rates=st.lists(st.floats(0.05, 20.0), min_size=1, max_size=12),
    gaps=st.lists(st.floats(0.1, 3.0), min_size=12, max_size=12),
    start=st.floats(-100.0, 100.0),
    mbit=st.floats(0.0, 50.0),
)
def test_transfer_end_inverts_the_integral(
    rates: list[float], gaps: list[float], start: float, mbit: float
) -> None:
    times = np.concatenate(([0.0], np.cumsum(gaps[: len(rates) - 1])))
    tr = BandwidthTrace("p", times, rates)
    end = tr.transfer_end(start, mbit)
    assert end >= start
    assert tr.mbit_between(start, end) == pytest.approx(mbit, rel=1e-9, abs=1e-9)
    shifted = tr.shifted(start)
    assert shifted.period_s == pytest.approx(tr.period_s)
    assert shifted.cumulative_mbit(end - start) == pytest.approx(mbit, rel=1e-6, abs=1e-6)


def test_generator_is_seeded() -> None:
    m = load_model()
    a, b, c = m.generate(3, 120.0), m.generate(3, 120.0), m.generate(4, 120.0)
    assert np.array_equal(a.time_s, b.time_s)
    assert np.array_equal(a.throughput_mbit_s, b.throughput_mbit_s)
    assert not np.array_equal(a.throughput_mbit_s[:5], c.throughput_mbit_s[:5])
    assert a.period_s >= 120.0
    half = m.generate(3, 120.0, scale=0.5)
    assert half.mean_mbit_s() < a.mean_mbit_s()


def test_trace_sets_are_disjoint_and_fixed() -> None:
    held = heldout_traces()
    assert len(held) == 8 and held[0].name == "synth_b1_0" and held[-1].name == "synth_b4_1"
    means = [t.mean_mbit_s() for t in held]
    # B1 (richest) .. B4 (poorest)
    assert np.mean(means[:2]) > np.mean(means[2:4]) > np.mean(means[4:6]) > np.mean(means[6:])
    train = training_traces(5)
    assert {t.name for t in train}.isdisjoint({t.name for t in held})
    assert np.array_equal(train[2].throughput_mbit_s, training_traces(3)[2].throughput_mbit_s)


@needs_hsdpa
def test_real_hsdpa_set_loads_and_the_shipped_fit_matches_it() -> None:
    traces = load_trace_dir(HSDPA)
    assert len(traces) == 60
    fit, held = hsdpa_split([t.name for t in traces])
    assert len(fit) == 40 and len(held) == 20 and not set(fit) & set(held)
    assert [t.name for t in hsdpa_heldout(traces)] == sorted(held)
    model = load_model()
    assert set(model.fitted_on) == set(fit)  # the shipped fit never saw the held-out third
    refit = fit_markov_model([t for t in traces if t.name in fit], n_states=model.n_states)
    assert refit.state_log_mean == pytest.approx(model.state_log_mean, abs=1e-9)

    def grid(ts: list[BandwidthTrace]) -> np.ndarray:
        return np.concatenate([[t.rate_at(x) for x in np.arange(0, t.period_s, 1.0)] for t in ts])

    real = grid([t for t in traces if t.name in held])
    synth = grid([model.generate(s, 300.0) for s in range(30)])
    # time-weighted distribution of the held-out real traces, within 20%
    for q in (10, 50, 90):
        assert np.percentile(synth, q) == pytest.approx(np.percentile(real, q), rel=0.2)
    assert synth.mean() == pytest.approx(real.mean(), rel=0.2)


def test_the_default_trace_folder_is_looked_up_in_one_place(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from sim.traces import locations

    checkout = tmp_path / "repo"
    monkeypatch.setattr(locations, "_CHECKOUT", checkout)
    monkeypatch.delenv(locations.SHARED_DIR_ENV, raising=False)
    assert locations.default_hsdpa_dir() is None
    message = locations.hsdpa_missing_message()
    assert str(tmp_path / "shared" / "data" / "hsdpa") in message and "--hsdpa" in message
    beside = tmp_path / "shared" / "data" / "hsdpa"
    beside.mkdir(parents=True)
    assert locations.default_hsdpa_dir() == beside
    # The environment's folder comes first when it holds the traces, and is named.
    elsewhere = tmp_path / "team"
    monkeypatch.setenv(locations.SHARED_DIR_ENV, str(elsewhere))
    assert locations.default_hsdpa_dir() == beside
    assert str(elsewhere / "data" / "hsdpa") in locations.hsdpa_missing_message()
    (elsewhere / "data" / "hsdpa").mkdir(parents=True)
    assert locations.default_hsdpa_dir() == elsewhere / "data" / "hsdpa"
