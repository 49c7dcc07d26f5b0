"""experiments/scripts/lateral_response.py: the model's centring gain on a route's straights."""

from __future__ import annotations

import json

import pytest

from tests.script_module import load_script


def _script():  # type: ignore[no-untyped-def]
    return load_script("lateral_response")


def test_the_shipped_model_centres_on_campus(capsys: pytest.CaptureFixture[str]) -> None:
    assert _script().main(["--route", "campus", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["route"] == "campus" and row["frames"] > 50
    # v3 steers back towards the centre line (0.73 at seed 0, 0.99 at seed 1, AMD EPYC)
    assert row["slope"] > 0.3 and row["correlation"] > 0.3
    # no bias, and offsets to either side corrected alike (within 0.1 rad)
    assert abs(row["intercept_rad"]) < 0.1
    assert abs(row["error_left_rad"]) < 0.1 and abs(row["error_right_rad"]) < 0.1


def test_too_few_straights_is_a_clear_error() -> None:
    with pytest.raises(SystemExit, match=r"only \d+ straight places"):
        _script().main(["--route", "campus", "--places", "2"])
