"""Rate limit (time as an argument) and the definition of a known drone."""

from __future__ import annotations

import pytest

from groundstation.admission import DroneAllowlist, TokenBucket

MS = 1_000_000


def test_token_bucket_allows_bursts_then_the_rate() -> None:
    b = TokenBucket(rate_hz=10.0, burst=3)
    assert [b.take(0) for _ in range(4)] == [True, True, True, False]
    assert not b.take(50 * MS)  # half a token
    assert b.take(100 * MS)
    assert not b.take(100 * MS)
    assert [b.take(10_000 * MS) for _ in range(4)] == [True, True, True, False]  # capped


def test_token_bucket_ignores_time_going_back() -> None:
    b = TokenBucket(rate_hz=1.0, burst=1)
    assert b.take(10**9)
    assert not b.take(0)


def test_token_bucket_refuses_nonsense() -> None:
    with pytest.raises(ValueError):
        TokenBucket(0.0, 1)


def test_curve_identity_must_match_the_header() -> None:
    a = DroneAllowlist(authenticated=True)
    assert a.check("d1", "d1") is None
    why = a.check("d2", "d1")
    assert why is not None and "belongs to 'd1'" in why


def test_insecure_allowlist() -> None:
    assert DroneAllowlist(False).check("anyone", None) is None
    a = DroneAllowlist(False, frozenset({"d1"}))
    assert a.check("d1", None) is None
    assert "not on this edge's allowlist" in (a.check("d2", None) or "")
