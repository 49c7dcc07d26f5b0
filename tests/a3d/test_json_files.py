"""Shipped and user JSON files: errors name the file and what is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest

from a3d.errors import ConfigError
from a3d.json_files import load_json, read_json_file, read_shipped_json


def test_shipped_and_user_files(tmp_path: Path) -> None:
    data, origin = read_shipped_json("a3d", "profiles/up_core.json")
    assert data["name"] == "up_core" and origin == "a3d/profiles/up_core.json"
    p = tmp_path / "x.json"
    p.write_text('{"a": 1}')
    assert load_json(p, "a3d", "profiles/up_core.json", "thing") == ({"a": 1}, str(p))


def test_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"cannot read thing .*nope\.json"):
        read_json_file(tmp_path / "nope.json", "thing")
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": 1,\n "b": }')
    with pytest.raises(ConfigError, match=r"bad\.json: not valid JSON .*line 2"):
        read_json_file(bad, "thing")
    with pytest.raises(ConfigError, match="run the generator"):
        read_shipped_json("a3d", "profiles/none.json", missing="run the generator")
