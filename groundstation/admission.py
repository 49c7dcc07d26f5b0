"""Who may be served, and how often: the drone allowlist and the per-drone rate limit. Pure.

A drone is *known* when:

* with CURVE (the default): its connection authenticated with a public key from the
  allowlist directory, and the ``drone_id`` in its header is the name that key is filed
  under (``<drone_id>.key``). ZAP refuses unlisted keys before any message arrives; a
  listed key claiming another drone's id gets ``ERROR_UNKNOWN_DRONE``.
* with ``--insecure``: its ``drone_id`` is in ``--allow-drone`` (repeatable); without
  that option every well-formed id is accepted (an open desk setup).
"""

from __future__ import annotations

from dataclasses import dataclass


class TokenBucket:
    """``rate_hz`` requests a second on average, bursts of ``burst``; time as an argument."""

    def __init__(self, rate_hz: float, burst: float) -> None:
        if not (rate_hz > 0 and burst >= 1):
            raise ValueError(f"need rate > 0 and burst >= 1, got {rate_hz}, {burst}")
        self.rate_hz = rate_hz
        self.burst = float(burst)
        self._tokens = float(burst)
        self._t_ns: int | None = None

    def take(self, now_ns: int) -> bool:
        if self._t_ns is None:
            self._t_ns = now_ns
        elif now_ns > self._t_ns:
            refill = (now_ns - self._t_ns) * self.rate_hz / 1e9
            self._tokens = min(self.burst, self._tokens + refill)
            self._t_ns = now_ns
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


@dataclass(frozen=True)
class DroneAllowlist:
    """``authenticated``: ids bound to CURVE keys; ``ids``: insecure allowlist (None: any)."""

    authenticated: bool
    ids: frozenset[str] | None = None

    def check(self, drone_id: str, user_id: str | None) -> str | None:
        """None when the drone may be served, else the reason for ERROR_UNKNOWN_DRONE."""
        if self.authenticated:
            if user_id != drone_id:
                return (
                    f"drone_id {drone_id!r} does not match this connection's key, which "
                    f"belongs to {user_id!r}"
                )
            return None
        if self.ids is not None and drone_id not in self.ids:
            return f"drone_id {drone_id!r} is not on this edge's allowlist"
        return None
