"""DronePose.toward: the pose between two samples (the log labeller's and the flight
analysis's interpolation, written once)."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from sim.world.camera import DronePose
from sim.world.geometry import wrap_angle

coord = st.floats(-1e4, 1e4)
angle = st.floats(-10.0, 10.0)
poses = st.builds(DronePose, coord, coord, coord, angle, angle, angle)


def _same_angle(a: float, b: float) -> bool:
    return abs(wrap_angle(a - b)) < 1e-9


@given(poses, poses)
def test_the_ends_are_the_samples(p: DronePose, q: DronePose) -> None:
    for w, end in ((0.0, p), (1.0, q)):
        r = p.toward(q, w)
        assert math.isclose(r.north_m, end.north_m, abs_tol=1e-6)
        assert math.isclose(r.east_m, end.east_m, abs_tol=1e-6)
        assert math.isclose(r.down_m, end.down_m, abs_tol=1e-6)
        assert _same_angle(r.yaw_rad, end.yaw_rad)
        assert -math.pi <= r.yaw_rad < math.pi


@given(poses, poses, st.floats(0.0, 1.0))
def test_the_yaw_turns_the_shorter_way(p: DronePose, q: DronePose, w: float) -> None:
    r = p.toward(q, w)
    gap = wrap_angle(q.yaw_rad - p.yaw_rad)  # within [-pi, pi): the shorter way
    assert abs(wrap_angle(r.yaw_rad - p.yaw_rad)) <= abs(gap) + 1e-9
    assert abs(wrap_angle(r.yaw_rad - p.yaw_rad - w * gap)) < 1e-9


def test_across_the_wrap() -> None:
    p = DronePose(0.0, 0.0, -2.5, math.pi - 0.1)
    q = DronePose(2.0, 4.0, -2.5, -math.pi + 0.1)
    r = p.toward(q, 0.5)
    assert (r.north_m, r.east_m) == (1.0, 2.0)
    assert _same_angle(r.yaw_rad, math.pi)  # through pi, not through 0
