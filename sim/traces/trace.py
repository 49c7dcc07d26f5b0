"""A bandwidth trace: piecewise-constant throughput over time, looped. Pure.

The throughput of sample ``i`` holds from ``time_s[i]`` until ``time_s[i + 1]``; the last
sample holds for the median sample interval, and then the trace starts over. Looping
lets any episode start anywhere in a trace and run as long as it needs (the same
convention as the adaptive-bitrate simulators these traces were cooked for).

Transfers integrate over the trace: a transfer of ``mbit`` started at ``t`` ends at the
first ``t_end`` with ``integral(t, t_end) b(u) du == mbit``, so the bandwidth may change
during a transfer. Everything is in seconds, Mbit and Mbit/s.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import numpy.typing as npt

from a3d.errors import InputError


class BandwidthTrace:
    """One trace. ``time_s`` starts at 0 and does not decrease; throughputs are >= 0.

    ``period_s`` (default: the last time plus the median sample interval) is when the
    trace starts over.
    """

    __slots__ = (
        "_b",
        "_cum",
        "_mbit_per_period",
        "_t",
        "name",
        "period_s",
        "throughput_mbit_s",
        "time_s",
    )

    def __init__(
        self,
        name: str,
        time_s: npt.ArrayLike,
        throughput_mbit_s: npt.ArrayLike,
        period_s: float | None = None,
    ) -> None:
        t = np.asarray(time_s, dtype=np.float64).reshape(-1)
        b = np.asarray(throughput_mbit_s, dtype=np.float64).reshape(-1)
        if t.size == 0 or t.shape != b.shape:
            raise InputError(
                f"trace {name!r}: needs one throughput per time and at least one sample"
            )
        if not (np.isfinite(t).all() and np.isfinite(b).all()):
            raise InputError(f"trace {name!r}: times and throughputs must be finite")
        t = t - t[0]
        steps = np.diff(t)
        if (steps < 0).any():
            i = int(np.flatnonzero(steps < 0)[0]) + 1
            raise InputError(f"trace {name!r}: time goes backwards at sample {i}")
        if (b < 0).any():
            i = int(np.flatnonzero(b < 0)[0])
            raise InputError(f"trace {name!r}: negative throughput at sample {i}")
        if period_s is None:
            last = float(np.median(steps[steps > 0])) if (steps > 0).any() else 1.0
            period_s = float(t[-1] + last)
        elif not (math.isfinite(period_s) and period_s > t[-1]):
            raise InputError(
                f"trace {name!r}: period {period_s} s must be longer than the last time {t[-1]} s"
            )
        seg = np.diff(np.append(t, period_s))
        cum = np.concatenate(([0.0], np.cumsum(b * seg)))
        self.name = name
        self.time_s: npt.NDArray[np.float64] = t
        self.throughput_mbit_s: npt.NDArray[np.float64] = b
        self.period_s = float(period_s)
        # Python lists: bisect on them is several times faster than numpy on scalars, and
        # the simulator asks for one transfer at a time.
        self._t: list[float] = t.tolist()
        self._b: list[float] = b.tolist()
        self._cum: list[float] = cum.tolist()
        self._mbit_per_period = float(cum[-1])

    def __repr__(self) -> str:
        return (
            f"BandwidthTrace({self.name!r}, {self.time_s.size} samples, "
            f"{self.period_s:.1f} s, mean {self.mean_mbit_s():.3f} Mbit/s)"
        )

    @property
    def duration_s(self) -> float:
        """One pass through the trace (before it loops)."""
        return self.period_s

    def mean_mbit_s(self) -> float:
        """Time-weighted mean throughput over one period."""
        return self._mbit_per_period / self.period_s

    def rate_at(self, t_s: float) -> float:
        """Throughput at time ``t_s`` (looped)."""
        x = t_s % self.period_s
        return self._b[bisect.bisect_right(self._t, x) - 1]

    def cumulative_mbit(self, t_s: float) -> float:
        """Mbit deliverable from time 0 to ``t_s`` (negative before time 0)."""
        n, x = divmod(t_s, self.period_s)
        i = bisect.bisect_right(self._t, x) - 1
        return n * self._mbit_per_period + self._cum[i] + self._b[i] * (x - self._t[i])

    def mbit_between(self, t0_s: float, t1_s: float) -> float:
        return self.cumulative_mbit(t1_s) - self.cumulative_mbit(t0_s)

    def mean_between(self, t0_s: float, t1_s: float) -> float:
        """Mean throughput over ``[t0, t1]`` (what a throughput probe would measure)."""
        if t1_s <= t0_s:
            return self.rate_at(t0_s)
        return self.mbit_between(t0_s, t1_s) / (t1_s - t0_s)

    def time_at_cumulative(self, mbit: float) -> float:
        """Earliest time by which ``mbit`` have been deliverable since time 0.

        Negative amounts and times continue the loop backwards, so windows may start
        before time 0.
        """
        per = self._mbit_per_period
        if per <= 0.0:
            return math.inf if mbit > 0.0 else 0.0
        n, rest = divmod(mbit, per)
        if rest == 0.0:
            # exactly a whole number of periods: the end of the previous one
            n, rest = n - 1, per
        # cum[i] < rest <= cum[i + 1]: segment i carries mass, so its rate is > 0
        i = bisect.bisect_left(self._cum, rest) - 1
        return n * self.period_s + self._t[i] + (rest - self._cum[i]) / self._b[i]

    def transfer_end(self, start_s: float, mbit: float) -> float:
        """When a transfer of ``mbit`` started at ``start_s`` is complete (inf: never)."""
        if mbit <= 0.0:
            return start_s
        return max(start_s, self.time_at_cumulative(self.cumulative_mbit(start_s) + mbit))

    def shifted(self, offset_s: float, name: str | None = None) -> BandwidthTrace:
        """The same looped trace, starting ``offset_s`` into it."""
        off = offset_s % self.period_s
        if off == 0.0:
            return self
        t, b = self.time_s, self.throughput_mbit_s
        i = int(np.searchsorted(t, off, side="right")) - 1
        nt = np.concatenate(([off], t[i + 1 :], t[: i + 1] + self.period_s)) - off
        nb = np.concatenate(([b[i]], b[i + 1 :], b[: i + 1]))
        keep = nt < self.period_s  # a sample landing exactly on the period holds for 0 s
        return BandwidthTrace(name or self.name, nt[keep], nb[keep], self.period_s)

    def scaled(self, factor: float, name: str | None = None) -> BandwidthTrace:
        """The same trace with every throughput multiplied by ``factor`` (>= 0)."""
        if not (factor >= 0 and math.isfinite(factor)):
            raise InputError(f"a trace scale must be a finite number >= 0, got {factor}")
        return BandwidthTrace(
            name or self.name, self.time_s.copy(), self.throughput_mbit_s * factor, self.period_s
        )
