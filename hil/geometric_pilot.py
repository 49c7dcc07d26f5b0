"""The geometric pilot: a perfect perceiver for virtual-time flights.

It decides from the frame's pose instead of its pixels: the steering label of
:mod:`hil.world.labels` (times a gain) and the collision label, the outputs a model
that had learnt its labels exactly would give. Flown through the app's own loop (the
latency, the scheduler, DroNet's command law, the supervisor), it separates what the
route and the latency allow from what the model perceives: a route this pilot flies at
some latency is one a model that learnt its labels would fly, and a gain below 1 shows
what a model that under-steers by that ratio would do. The reverse is not a bound: the
collision label is 0 or 1, so the pilot stops for good at an obstacle in its path,
where a model whose collision output stays below 1 creeps on, turns and may pass.

Only the simulator knows the frame's pose, so this exists in virtual time only
(``--pilot label`` of ``a3d hil run --clock virtual`` and ``a3d study``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from a3d.errors import ConfigError
from a3d.nav.engines import NavOutput
from hil.world.camera import DronePose
from hil.world.labels import LabelConfig, labels_for
from hil.world.route import Route

MODEL = "model"
LABEL = "label"
MAX_GAIN = 5.0


@dataclass(frozen=True)
class PilotSpec:
    """Who decides in a virtual flight: ``model``, or ``label`` / ``label:K``."""

    kind: str = MODEL
    gain: float = 1.0

    @classmethod
    def parse(cls, text: str) -> PilotSpec:
        kind, sep, gain_text = text.strip().partition(":")
        if kind == MODEL and not sep:
            return cls()
        if kind != LABEL:
            raise ConfigError(
                f"pilot {text!r}: use {MODEL!r}, {LABEL!r} or '{LABEL}:K' (the label times K)"
            )
        if not sep:
            return cls(LABEL, 1.0)
        try:
            gain = float(gain_text)
        except ValueError:
            raise ConfigError(f"pilot {text!r}: K must be a number, e.g. {LABEL}:0.6") from None
        if not (math.isfinite(gain) and 0.0 < gain <= MAX_GAIN):
            raise ConfigError(f"pilot {text!r}: K must be in (0, {MAX_GAIN:g}], got {gain:g}")
        return cls(LABEL, gain)

    @property
    def is_model(self) -> bool:
        return self.kind == MODEL


@dataclass
class GeometricPilot:
    """The labels of a pose on one route, as a decision (``gain`` scales the steering)."""

    route: Route
    gain: float = 1.0
    labels: LabelConfig = field(default_factory=LabelConfig)
    # The last projection: a hint that keeps it on the right lap of a route that crosses
    # near itself, as the flight monitor's own projection does.
    _s_hint_m: float | None = None

    def decide(self, pose: DronePose) -> NavOutput:
        lab = labels_for(self.route, pose, self._s_hint_m, self.labels)
        self._s_hint_m = lab.s_m
        return NavOutput(self.gain * lab.steering_rad, float(lab.collision))


def pilot_for(spec_text: str, route: Route) -> GeometricPilot | None:
    """The flight's geometric pilot, or None when the model decides."""
    p = PilotSpec.parse(spec_text)
    return None if p.is_model else GeometricPilot(route, p.gain)


__all__ = ["LABEL", "MODEL", "GeometricPilot", "PilotSpec", "pilot_for"]
