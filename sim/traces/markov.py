"""A seeded synthetic trace generator: a Markov-modulated log-normal throughput process.

Fitted to the HSDPA traces, whose samples are taken once a chunk of about 1.5 Mbit has
arrived (so the sample interval is short when the link is fast). The model keeps both
properties:

* a hidden state ``k`` (one of ``K`` throughput levels, the quantiles of log throughput)
  follows a Markov chain, one step per sample, with the transition matrix counted from
  the traces;
* in state ``k`` a sample's throughput is log-normal with the state's mean and spread;
* the sample lasts ``chunk_mbit / throughput`` seconds, with ``chunk_mbit`` log-normal
  (fitted), clipped to the observed range of intervals.

The fitted parameters are a small JSON file shipped with the package
(``sim/traces/hsdpa_fit.json``), so generating traces needs no download.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError, InputError
from a3d.json_files import load_json
from sim.traces.trace import BandwidthTrace

SHIPPED_FIT = "hsdpa_fit.json"


@dataclass(frozen=True)
class MarkovTraceModel:
    """Parameters of the generator (see the module docstring)."""

    state_log_mean: tuple[float, ...]  # per state: mean of ln(throughput in Mbit/s)
    state_log_std: tuple[float, ...]
    transition: tuple[tuple[float, ...], ...]  # row-stochastic, K x K, per sample
    initial: tuple[float, ...]  # initial state distribution (the stationary one)
    chunk_log_mean: float  # ln(Mbit) of the data per sample
    chunk_log_std: float
    min_interval_s: float
    max_interval_s: float
    fitted_on: tuple[str, ...] = ()  # names of the traces the fit used
    source: str = ""

    def __post_init__(self) -> None:
        k = len(self.state_log_mean)
        if k == 0 or len(self.state_log_std) != k or len(self.initial) != k:
            raise ConfigError("a Markov trace model needs the same number of states everywhere")
        p = np.asarray(self.transition, dtype=np.float64)
        if p.shape != (k, k) or (p < 0).any() or not np.allclose(p.sum(axis=1), 1.0, atol=1e-6):
            raise ConfigError("the transition matrix must be K x K with rows summing to 1")
        if not (0 < self.min_interval_s < self.max_interval_s):
            raise ConfigError("need 0 < min_interval_s < max_interval_s")

    @property
    def n_states(self) -> int:
        return len(self.state_log_mean)

    def generate(
        self, seed: int, duration_s: float, scale: float = 1.0, name: str | None = None
    ) -> BandwidthTrace:
        """A trace of at least ``duration_s`` seconds; the same seed gives the same trace.

        ``scale`` multiplies every throughput (a poorer or richer link with the same
        dynamics); the sample intervals follow the scaled throughput.
        """
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise InputError(f"trace duration must be > 0 s, got {duration_s}")
        if not (scale > 0 and math.isfinite(scale)):
            raise InputError(f"trace scale must be > 0, got {scale}")
        rng = np.random.default_rng(seed)
        cdf = np.cumsum(np.asarray(self.transition), axis=1)
        mean = np.asarray(self.state_log_mean)
        std = np.asarray(self.state_log_std)
        k = int(rng.choice(self.n_states, p=np.asarray(self.initial)))
        times: list[float] = []
        rates: list[float] = []
        t = 0.0
        while t < duration_s:
            b = scale * math.exp(rng.normal(mean[k], std[k]))
            chunk = math.exp(rng.normal(self.chunk_log_mean, self.chunk_log_std))
            dt = min(max(chunk / b, self.min_interval_s), self.max_interval_s)
            times.append(t)
            rates.append(b)
            t += dt
            k = min(int(np.searchsorted(cdf[k], rng.random(), side="right")), self.n_states - 1)
        return BandwidthTrace(
            name or f"synthetic_seed{seed}_x{scale:g}", np.asarray(times), np.asarray(rates), t
        )

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["transition"] = [list(r) for r in self.transition]
        return d

    @classmethod
    def from_json(cls, data: Any, origin: str = "<trace model>") -> MarkovTraceModel:
        if not isinstance(data, dict):
            raise ConfigError(f"{origin}: a trace model is a JSON object")
        try:
            return cls(
                state_log_mean=tuple(float(v) for v in data["state_log_mean"]),
                state_log_std=tuple(float(v) for v in data["state_log_std"]),
                transition=tuple(tuple(float(v) for v in row) for row in data["transition"]),
                initial=tuple(float(v) for v in data["initial"]),
                chunk_log_mean=float(data["chunk_log_mean"]),
                chunk_log_std=float(data["chunk_log_std"]),
                min_interval_s=float(data["min_interval_s"]),
                max_interval_s=float(data["max_interval_s"]),
                fitted_on=tuple(str(v) for v in data.get("fitted_on", ())),
                source=str(data.get("source", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{origin}: bad trace model ({exc!r})") from None


def fit_markov_model(
    traces: Sequence[BandwidthTrace], n_states: int = 8, source: str = ""
) -> MarkovTraceModel:
    """Fit the generator to traces (each sample is one observation of the chain)."""
    if not traces:
        raise InputError("fitting a trace model needs at least one trace")
    if n_states < 1:
        raise InputError(f"a trace model needs >= 1 state, got {n_states}")
    logs: list[npt.NDArray[np.float64]] = []
    chunks: list[npt.NDArray[np.float64]] = []
    intervals: list[npt.NDArray[np.float64]] = []
    for tr in traces:
        b = tr.throughput_mbit_s
        if (b <= 0).any():
            raise InputError(f"trace {tr.name!r}: the log-normal fit needs throughputs > 0")
        dt = np.diff(np.append(tr.time_s, tr.period_s))
        logs.append(np.log(b))
        chunks.append(np.log(np.maximum(b * dt, 1e-9)))
        intervals.append(dt)
    all_logs = np.concatenate(logs)
    edges = np.quantile(all_logs, np.linspace(0, 1, n_states + 1)[1:-1])
    counts = np.full((n_states, n_states), 1e-3)  # a little smoothing keeps rows valid
    state_vals: list[list[float]] = [[] for _ in range(n_states)]
    for lg in logs:
        s = np.searchsorted(edges, lg, side="right")
        for a, b in itertools.pairwise(s):
            counts[a, b] += 1.0
        for k, v in zip(s, lg, strict=True):
            state_vals[int(k)].append(float(v))
    trans = counts / counts.sum(axis=1, keepdims=True)
    # stationary distribution: the left eigenvector for eigenvalue 1
    w, v = np.linalg.eig(trans.T)
    pi = np.real(v[:, int(np.argmin(np.abs(w - 1.0)))])
    pi = np.abs(pi) / np.abs(pi).sum()
    mean = tuple(float(np.mean(x)) if x else 0.0 for x in state_vals)
    std = tuple(float(np.std(x)) if len(x) > 1 else 0.0 for x in state_vals)
    all_chunks = np.concatenate(chunks)
    all_dt = np.concatenate(intervals)
    return MarkovTraceModel(
        state_log_mean=mean,
        state_log_std=std,
        transition=tuple(tuple(float(x) for x in row) for row in trans),
        initial=tuple(float(x) for x in pi),
        chunk_log_mean=float(np.mean(all_chunks)),
        chunk_log_std=float(np.std(all_chunks)),
        min_interval_s=float(np.min(all_dt)),
        max_interval_s=float(np.max(all_dt)),
        fitted_on=tuple(tr.name for tr in traces),
        source=source,
    )


def load_model(path: str | Path | None = None) -> MarkovTraceModel:
    """The shipped fit (default) or a model file written by :func:`save_model`."""
    data, origin = load_json(path, "sim.traces", SHIPPED_FIT, "trace model")
    return MarkovTraceModel.from_json(data, origin)


def save_model(model: MarkovTraceModel, path: str | Path) -> None:
    Path(path).write_text(json.dumps(model.to_json(), indent=1) + "\n")
