"""The geometric pilot: a perfect perceiver for virtual-time flights.

It decides from the frame's pose instead of its pixels: the steering label of
:mod:`sim.world.labels` (times a gain) and the collision label, the outputs a model
that had learnt its labels exactly would give. Flown through the app's own loop (the
latency, the scheduler, DroNet's command law, the supervisor), it separates what the
route and the latency allow from what the model perceives: a route this pilot flies at
some latency is one a model that learnt its labels would fly, and a gain below 1 shows
what a model that under-steers by that ratio would do; a bias and noise on top make it
an imperfect perceiver with a model's error (``label:K,bias=B,noise=S``, the noise white
or, with ``corr=L``, correlated over L metres of the route as a model's error on one
stretch of road is), and ``near=`` / ``far=`` move the label's look-ahead points.
The reverse is not a bound: the collision label is 0 or 1, so the pilot stops for good
at an obstacle in its path, where a model whose collision output stays below 1 creeps
on, turns and may pass.

Only the simulator knows the frame's pose, so this exists in virtual time only
(``--pilot label`` of ``a3d hil run --clock virtual`` and ``a3d study``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from a3d.errors import ConfigError
from a3d.nav.engines import NavOutput
from sim.world.camera import DronePose
from sim.world.labels import LabelConfig, labels_for
from sim.world.route import Route

MODEL = "model"
LABEL = "label"
MAX_GAIN = 5.0
MAX_ERROR_RAD = 1.0  # bias and noise bounds: beyond a radian it is no perceiver at all
MAX_LOOKAHEAD_M = 100.0
MAX_CORRELATION_M = 1000.0
_KEYS = ("gain", "bias", "noise", "corr", "near", "far")


@dataclass(frozen=True)
class PilotSpec:
    """Who decides in a virtual flight: ``model``, or the label pilot,
    ``label[:K][,bias=B][,noise=S][,corr=L][,near=N][,far=F]``.

    ``K`` scales the label (a model that under-steers by that ratio), ``bias`` (rad) is
    added to every decision and ``noise`` (rad) is the standard deviation of white
    Gaussian noise added per decision, drawn from the flight's seed: an imperfect
    perceiver with a model's error, to find what error the command law and the latency
    tolerate. ``corr`` (m, default 0: white) correlates that noise along the route, an
    Ornstein-Uhlenbeck process in the distance flown whose correlation falls to 1/e
    over ``corr`` metres: a model's error comes from the road it sees, so it persists
    over a stretch of road rather than changing from frame to frame. ``near`` and
    ``far`` (m) move the label's two look-ahead points
    (:class:`sim.world.labels.LabelConfig`), to ask which label a model should learn.
    """

    kind: str = MODEL
    gain: float = 1.0
    bias_rad: float = 0.0
    noise_rad: float = 0.0
    lookahead_m: float = LabelConfig.lookahead_m
    far_lookahead_m: float = LabelConfig.far_lookahead_m
    noise_corr_m: float = 0.0

    @classmethod
    def parse(cls, text: str) -> PilotSpec:
        kind, sep, rest = text.strip().partition(":")
        if kind == MODEL and not sep:
            return cls()
        if kind != LABEL:
            raise ConfigError(
                f"pilot {text!r}: use {MODEL!r}, {LABEL!r} or '{LABEL}:K' (the label times K),"
                f" optionally with ',bias=B,noise=S,corr=L,near=N,far=F'"
            )
        if not sep:
            return cls(LABEL)
        values: dict[str, float] = {}
        for i, item in enumerate(rest.split(",")):
            key, eq, value_text = item.strip().partition("=")
            if not eq:  # the bare number: the gain, first only
                key, value_text = ("gain", key) if i == 0 else (key, "")
            if key not in _KEYS or key in values:
                raise ConfigError(
                    f"pilot {text!r}: {item.strip()!r} is not one of K, "
                    + ", ".join(f"{k}=" for k in _KEYS[1:])
                    + " (each once)"
                )
            try:
                values[key] = float(value_text)
            except ValueError:
                raise ConfigError(
                    f"pilot {text!r}: {key} must be a number, e.g. {LABEL}:0.6,bias=0.05"
                ) from None
        spec = cls(
            LABEL,
            values.get("gain", 1.0),
            values.get("bias", 0.0),
            values.get("noise", 0.0),
            values.get("near", LabelConfig.lookahead_m),
            values.get("far", LabelConfig.far_lookahead_m),
            values.get("corr", 0.0),
        )
        spec._check(text)
        return spec

    def _check(self, text: str) -> None:
        def bad(what: str, value: float, bounds: str) -> ConfigError:
            return ConfigError(f"pilot {text!r}: {what} must be in {bounds}, got {value:g}")

        if not (math.isfinite(self.gain) and 0.0 < self.gain <= MAX_GAIN):
            raise bad("K", self.gain, f"(0, {MAX_GAIN:g}]")
        if not (math.isfinite(self.bias_rad) and abs(self.bias_rad) <= MAX_ERROR_RAD):
            raise bad("bias", self.bias_rad, f"[-{MAX_ERROR_RAD:g}, {MAX_ERROR_RAD:g}] rad")
        if not (math.isfinite(self.noise_rad) and 0.0 <= self.noise_rad <= MAX_ERROR_RAD):
            raise bad("noise", self.noise_rad, f"[0, {MAX_ERROR_RAD:g}] rad")
        if not (math.isfinite(self.noise_corr_m) and 0.0 <= self.noise_corr_m <= MAX_CORRELATION_M):
            raise bad("corr", self.noise_corr_m, f"[0, {MAX_CORRELATION_M:g}] m")
        for what, v in (("near", self.lookahead_m), ("far", self.far_lookahead_m)):
            if not (math.isfinite(v) and 0.0 < v <= MAX_LOOKAHEAD_M):
                raise bad(what, v, f"(0, {MAX_LOOKAHEAD_M:g}] m")
        if self.lookahead_m >= self.far_lookahead_m:  # the far point would come first
            raise ConfigError(
                f"pilot {text!r}: near ({self.lookahead_m:g} m) must be closer than far "
                f"({self.far_lookahead_m:g} m)"
            )

    @property
    def is_model(self) -> bool:
        return self.kind == MODEL

    @property
    def labels(self) -> LabelConfig:
        return LabelConfig(lookahead_m=self.lookahead_m, far_lookahead_m=self.far_lookahead_m)


@dataclass
class GeometricPilot:
    """The labels of a pose on one route, as a decision: ``gain`` times the steering
    label, plus ``bias_rad`` and noise of ``noise_rad`` drawn from ``seed``, white or
    correlated over ``noise_corr_m`` of the distance flown."""

    route: Route
    gain: float = 1.0
    labels: LabelConfig = field(default_factory=LabelConfig)
    bias_rad: float = 0.0
    noise_rad: float = 0.0
    seed: int = 0
    noise_corr_m: float = 0.0
    # The last projection: a hint that keeps it on the right lap of a route that crosses
    # near itself, as the flight monitor's own projection does.
    _s_hint_m: float | None = None
    _rng: np.random.Generator = field(init=False, repr=False)
    _noise_rad: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def decide(self, pose: DronePose) -> NavOutput:
        last_s = self._s_hint_m
        lab = labels_for(self.route, pose, self._s_hint_m, self.labels)
        self._s_hint_m = lab.s_m
        steering = self.gain * lab.steering_rad + self.bias_rad
        if self.noise_rad > 0.0:  # no draw without noise: a noiseless flight's RNG is idle
            steering += self._noise(lab.s_m, last_s)
        return NavOutput(steering, float(lab.collision))

    def _noise(self, s_m: float, last_s_m: float | None) -> float:
        w = float(self._rng.standard_normal())
        if self.noise_corr_m <= 0.0 or self._noise_rad is None or last_s_m is None:
            self._noise_rad = self.noise_rad * w  # white, or the process's first draw
        else:
            # The exact Ornstein-Uhlenbeck step over the distance moved: the variance
            # stays noise_rad**2 whatever the decision rate or the speed (hovering in
            # place keeps the error, as a model looking at the same road would).
            a = math.exp(-abs(s_m - last_s_m) / self.noise_corr_m)
            self._noise_rad = a * self._noise_rad + math.sqrt(1.0 - a * a) * self.noise_rad * w
        return self._noise_rad


def pilot_for(spec_text: str, route: Route, seed: int = 0) -> GeometricPilot | None:
    """The flight's geometric pilot, or None when the model decides; ``seed`` draws its
    noise (the flight's seed, so a study's seeds give independent draws)."""
    p = PilotSpec.parse(spec_text)
    if p.is_model:
        return None
    return GeometricPilot(route, p.gain, p.labels, p.bias_rad, p.noise_rad, seed, p.noise_corr_m)


__all__ = ["LABEL", "MODEL", "GeometricPilot", "PilotSpec", "pilot_for"]
