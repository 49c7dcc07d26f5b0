"""Message contracts: round trips, NaN survival, SI-unit naming, and current gencode."""

from __future__ import annotations

import filecmp
import math
import re
from pathlib import Path

import pytest
from google.protobuf.descriptor import FieldDescriptor

from a3d import msgs
from a3d.topics import TOPICS, logged_topics, topic

REPO = Path(__file__).resolve().parents[2]

_EXPORTED = [getattr(msgs, n) for n in msgs.__all__ if hasattr(getattr(msgs, n), "FromString")]
# Message types that only ever appear inside another message (Vector3, per-drone rows of
# a stats message) are values, not messages of their own: they carry no timestamp.
_PARTS = {
    f.message_type.full_name
    for cls in _EXPORTED
    for f in cls.DESCRIPTOR.fields
    if f.message_type is not None
}
ALL_MESSAGES = [
    cls
    for cls in _EXPORTED
    if cls.DESCRIPTOR.full_name not in _PARTS or "timestamp_ns" in cls.DESCRIPTOR.fields_by_name
]

# A float field's name ends in a unit, or names a dimensionless quantity.
_UNIT = re.compile(r"_(m|m_s|rad|rad_s|s|ns|mbit_s|px|frac|prob)$")
_DIMENSIONLESS = {
    "x",
    "y",
    "z",
    "qon",
    "profile_cores",
    "complexity",
    "dynamics",
    "edge_cores",
    "allocated_cores",
    "enforced_cores",
    "total_cores",
}


def test_round_trip_keeps_every_field() -> None:
    d = msgs.NavDecision(
        timestamp_ns=5,
        frame_sequence=7,
        steering_rad=-0.25,
        collision_prob=0.5,
        capture_time_ns=1,
        ready_time_ns=5,
        action=msgs.SchedulerAction(
            resolution_px=224, location=msgs.Location.LOCATION_EDGE, jpeg_quality=60
        ),
        location=msgs.Location.LOCATION_ONBOARD,
        fallback=msgs.NavDecision.Fallback.FALLBACK_EDGE_LATE,
    )
    back = msgs.NavDecision.FromString(d.SerializeToString())
    assert back == d
    assert back.action.resolution_px == 224


def test_nan_means_invalid_and_survives_the_wire() -> None:
    s = msgs.SchedulerState(timestamp_ns=1, complexity=math.nan, bandwidth_mbit_s=3.5)
    back = msgs.SchedulerState.FromString(s.SerializeToString())
    assert math.isnan(back.complexity)
    assert back.bandwidth_mbit_s == 3.5


@pytest.mark.parametrize("cls", ALL_MESSAGES, ids=lambda c: c.__name__)
def test_every_message_has_one_timestamp_and_units(cls: type) -> None:
    fields = cls.DESCRIPTOR.fields
    assert [f.name for f in fields].count("timestamp_ns") == 1
    for f in fields:
        if f.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
            assert _UNIT.search(f.name) or f.name in _DIMENSIONLESS, (
                f"{cls.__name__}.{f.name} has no SI unit suffix"
            )


def test_topic_registry() -> None:
    t = topic("/nav/decision")
    assert t.msg_type is msgs.NavDecision and t.logged and t.depth > 1
    assert topic("/camera/frame").depth == 1
    assert all(t.name.startswith("/") for t in TOPICS.values())
    assert {t.name for t in logged_topics()} >= {"/control/setpoint", "/edge/allocation"}
    with pytest.raises(Exception, match="unknown topic"):
        topic("/nope")


def test_generated_code_is_current(tmp_path: Path) -> None:
    pytest.importorskip("grpc_tools")
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_msgs", REPO / "scripts" / "gen_msgs.py")
    assert spec and spec.loader
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    produced = gen.generate(tmp_path)
    assert produced, "the generator produced nothing"
    for path in produced:
        committed = REPO / "a3d" / "msgs" / path.name
        assert committed.exists(), f"{committed.name} is not committed: run scripts/gen_msgs.py"
        assert filecmp.cmp(path, committed, shallow=False), (
            f"{committed.name} is stale: run python scripts/gen_msgs.py and commit"
        )
