"""R(b): the logarithmic fit, its clipping, the shipped fit and its data."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from a3d.errors import ConfigError
from groundstation.regression import (
    OffloadRegression,
    fit_log_regression,
    load_regression,
    parse_regression,
)

REPO = Path(__file__).resolve().parents[2]


def test_fit_recovers_known_coefficients() -> None:
    b = np.geomspace(0.3, 30, 40)
    f = 0.2 + 0.15 * np.log(b)
    reg = fit_log_regression(b, f)
    assert reg.intercept == pytest.approx(0.2)
    assert reg.slope == pytest.approx(0.15)
    assert reg.r_squared == pytest.approx(1.0)


def test_ratio_is_clipped_and_zero_without_bandwidth() -> None:
    reg = OffloadRegression(0.3, 0.25)
    np.testing.assert_allclose(reg.ratios([0.0, -1.0, 1e-6, 1.0, 1e6]), [0, 0, 0, 0.3, 1.0])
    with pytest.raises(ValueError, match="NaN"):
        reg.ratio(math.nan)


def test_fit_refuses_bad_data() -> None:
    with pytest.raises(ConfigError, match="two observations"):
        fit_log_regression([1.0], [0.5])
    with pytest.raises(ConfigError, match="positive"):
        fit_log_regression([0.0, 1.0], [0.1, 0.5])
    with pytest.raises(ConfigError, match=r"\[0, 1\]"):
        fit_log_regression([1.0, 2.0], [0.1, 1.5])
    with pytest.raises(ConfigError, match="same bandwidth"):
        fit_log_regression([2.0, 2.0], [0.1, 0.5])
    # a ratio that falls with bandwidth is refused before it is written, not by every
    # flight that loads it
    with pytest.raises(ConfigError, match="falls with bandwidth"):
        fit_log_regression([1.0, 2.0, 4.0], [0.9, 0.5, 0.1])


def test_a_constant_ratio_fits_a_flat_line_that_round_trips() -> None:
    """A policy that offloads every window at every bandwidth: R = 1, slope exactly 0
    (least squares gives float noise, once -1e-16, which the loader refuses)."""
    reg = fit_log_regression([0.25, 1.0, 4.0, 11.3], [1.0, 1.0, 1.0, 1.0])
    assert (reg.intercept, reg.slope) == (1.0, 0.0)
    text = json.dumps(reg.to_json(), allow_nan=False)
    back = parse_regression(json.loads(text), "test")
    assert (back.intercept, back.slope) == (1.0, 0.0) and math.isnan(back.r_squared)


def test_parse_names_the_problem() -> None:
    with pytest.raises(ConfigError, match=r"x\.json: needs numeric"):
        parse_regression({"slope": 1}, "x.json")
    with pytest.raises(ConfigError, match=r"slope -0\.1 < 0"):
        parse_regression({"intercept": 0.1, "slope": -0.1}, "x.json")


def test_shipped_fit_matches_its_data(tmp_path: Path) -> None:
    """The shipped JSON is what the fitting script gives on the data its source names:
    the trained a3d policy's offloading ratio, not the Dynamic-rule stand-in."""
    sys.path.insert(0, str(REPO / "scripts"))
    import fit_offload_regression as script

    shipped = load_regression()
    assert shipped.slope > 0
    m = re.match(r"least squares on (\d+) observations in (\S+): ", shipped.source)
    assert m, shipped.source  # it says how it was made
    data = REPO / m.group(2)
    assert data != script.DEFAULT_CSV and "STAND-IN" not in shipped.source
    text = data.read_text()
    assert text.startswith("# offloading ratio of the trained a3d scheduler")
    out = tmp_path / "r.json"
    script.fit(data, out)
    refit = json.loads(out.read_text())
    assert refit["intercept"] == pytest.approx(shipped.intercept)
    assert refit["slope"] == pytest.approx(shipped.slope)
    assert refit["samples"] == shipped.samples == int(m.group(1))
    b, f, _ = script.read_csv(data)
    # More bandwidth, more offloading, on average over the sweep (by how much is the
    # policy's: 0.659 -> 0.663 for the policy of 2026-12-24, whose offloading follows
    # the edge cores and hardly the bandwidth of this grid)
    lo = np.mean([fi for bi, fi in zip(b, f, strict=True) if bi <= 0.5])
    hi = np.mean([fi for bi, fi in zip(b, f, strict=True) if bi >= 8])
    assert hi > lo
    # The script's no-argument run refits exactly this; the Dynamic-rule stand-in the
    # allocator used before stays, marked as such (`generate` regenerates it).
    assert data == script.TRAINED_CSV
    assert script.DEFAULT_CSV.read_text().startswith("# STAND-IN DATA")


def test_csv_errors_name_the_line(tmp_path: Path) -> None:
    sys.path.insert(0, str(REPO / "scripts"))
    import fit_offload_regression as script

    p = tmp_path / "obs.csv"
    p.write_text("# comment\nmean_bandwidth_mbit_s,offload_ratio\n1,0.5\nx,0.2\n")
    with pytest.raises(ConfigError, match=r"obs.csv:4"):
        script.read_csv(p)
