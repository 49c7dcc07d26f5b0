"""Trained scheduler policies run with plain numpy (no torch on the drone's hot path).

A policy file is a small ``.npz`` holding the actor's (or Q-network's) layers and what
it expects as input::

    layer{i}_w  float32 (in, out)     layer{i}_b  float32 (out,)     (i = 0 .. n-1)
    activation  "tanh" | "relu"       (between hidden layers; the last layer is linear)
    encoding    "eie" | "raw"         (a3d.scheduler.observation)
    encoder_version  int
    meta_json   JSON text: algorithm, reward, seed, timesteps, training traces ...
    baseline_cores_upper float64 (k,), baseline_actions int64 (k,), baseline_margin
                float64 ()      (optional: a :class:`~a3d.scheduler.baseline.CoresBaseline`)

The action is the argmax of the last layer (a categorical policy's mode, or the greedy
action of a Q-network): the deterministic action SB3 returns for the same state. With a
baseline, the policy keeps its edge-cores band's action unless the argmax's output beats
that action's by more than the margin, and always at take-off (no previous window).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError
from a3d.scheduler.actions import ACTIONS, N_ACTIONS, Action
from a3d.scheduler.baseline import FIRST_WINDOW_COLUMN, CoresBaseline
from a3d.scheduler.observation import (
    ENCODER_VERSION,
    ENCODINGS,
    OBS_DIM,
    Encoding,
    SchedulerObservation,
    encode,
)

Activation = Literal["tanh", "relu"]
SHIPPED_POLICIES: tuple[str, ...] = ("a3d", "a3d-noeie", "a3d-lat", "a3d-a2c", "dqn")
Layer = tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]


class MLPPolicy:
    """A feed-forward policy; ``act`` maps an observation to an :class:`Action`."""

    def __init__(
        self,
        name: str,
        layers: Sequence[Layer],
        activation: Activation,
        encoding: Encoding,
        meta: Mapping[str, Any] | None = None,
        baseline: CoresBaseline | None = None,
    ) -> None:
        if not layers:
            raise ConfigError(f"policy {name!r} has no layers")
        if activation not in ("tanh", "relu"):
            raise ConfigError(f"policy {name!r}: unknown activation {activation!r}")
        if encoding not in ENCODINGS:
            raise ConfigError(f"policy {name!r}: unknown observation encoding {encoding!r}")
        ws: list[npt.NDArray[np.float32]] = []
        bs: list[npt.NDArray[np.float32]] = []
        width = OBS_DIM
        for i, (w, b) in enumerate(layers):
            w = np.ascontiguousarray(w, dtype=np.float32)
            b = np.ascontiguousarray(b, dtype=np.float32).reshape(-1)
            if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
                raise ConfigError(
                    f"policy {name!r}: layer {i} has shape {w.shape} / {b.shape}, "
                    f"expected ({width}, n) / (n,)"
                )
            width = w.shape[1]
            ws.append(w)
            bs.append(b)
        if width != N_ACTIONS:
            raise ConfigError(f"policy {name!r}: {width} outputs, the action space has {N_ACTIONS}")
        self.name = name
        self.activation: Activation = activation
        self.encoding: Encoding = encoding
        self.meta: dict[str, Any] = dict(meta or {})
        self.baseline = baseline
        self._ws = ws
        self._bs = bs
        self._act = np.tanh if activation == "tanh" else _relu
        # The single-observation path (every decision, in every harness) allocates no
        # array and makes one numpy call per layer less: each layer's bias is the last
        # row of an augmented weight matrix, and each layer's input buffer ends in a
        # constant 1 (a decision is ~3 us per numpy call on a small CPU). Not
        # re-entrant: a policy object belongs to one loop (the drone's, or an env's).
        self._wa = [
            np.ascontiguousarray(np.vstack([w, b[None, :]])) for w, b in zip(ws, bs, strict=True)
        ]
        self._in = [np.ones(w.shape[0] + 1, dtype=np.float32) for w in ws]
        self._out = [buf[:-1] for buf in self._in[1:]] + [np.empty(width, dtype=np.float32)]

    def __reduce__(self) -> tuple[Any, ...]:
        # Rebuilt from its layers: pickling would copy the layer buffers apart from the
        # views into them that act_index writes through, and a policy sent to a worker
        # process would then read stale inputs (every decision garbage).
        return (
            type(self),
            (self.name, self.layers, self.activation, self.encoding, self.meta, self.baseline),
        )

    @property
    def layers(self) -> list[Layer]:
        return list(zip(self._ws, self._bs, strict=True))

    def outputs(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Logits (or Q-values) for one encoded observation or a batch of them."""
        h = np.asarray(x, dtype=np.float32)
        last = len(self._ws) - 1
        for i, (w, b) in enumerate(zip(self._ws, self._bs, strict=True)):
            h = h @ w + b
            if i < last:
                h = self._act(h)
        return h

    def act_index(self, x: npt.NDArray[np.float32]) -> int:
        """The action of one encoded observation, computed in place (the bias folded into
        the weights: equal to :meth:`outputs` up to float rounding)."""
        if x.ndim != 1 or x.dtype != np.float32:
            x = np.asarray(x, dtype=np.float32).reshape(OBS_DIM)
        self._in[0][:-1] = x
        last = len(self._wa) - 1
        for i, (wa, h, out) in enumerate(zip(self._wa, self._in, self._out, strict=True)):
            np.dot(h, wa, out=out)
            if i < last:
                self._act(out, out=out)
        q = self._out[-1]
        a = int(q.argmax())
        base = self.baseline
        if base is not None:
            b = base.band_action(x)
            if not q[a] - q[b] > base.margin or x[FIRST_WINDOW_COLUMN] == 0.0:
                return b
        return a

    def act_batch(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        q = self.outputs(x)
        a = np.argmax(q, axis=-1)
        base = self.baseline
        if base is None:
            return a
        b = base.band_actions(x)
        rows = np.arange(q.shape[0])
        override = (q[rows, a] - q[rows, b] > base.margin) & (x[:, FIRST_WINDOW_COLUMN] != 0.0)
        return np.where(override, a, b)

    def with_baseline(self, baseline: CoresBaseline | None) -> MLPPolicy:
        """The same network with another (or no) baseline."""
        return MLPPolicy(
            self.name, self.layers, self.activation, self.encoding, self.meta, baseline
        )

    def act(self, observation: SchedulerObservation) -> Action:
        return ACTIONS[self.act_index(encode(observation, self.encoding))]

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {}
        for i, (w, b) in enumerate(zip(self._ws, self._bs, strict=True)):
            arrays[f"layer{i}_w"] = w
            arrays[f"layer{i}_b"] = b
        arrays["activation"] = np.array(self.activation)
        arrays["encoding"] = np.array(self.encoding)
        arrays["encoder_version"] = np.array(ENCODER_VERSION)
        arrays["meta_json"] = np.array(json.dumps(self.meta, sort_keys=True))
        if self.baseline is not None:
            arrays["baseline_cores_upper"] = np.array(self.baseline.cores_upper)
            arrays["baseline_actions"] = np.array(self.baseline.actions, dtype=np.int64)
            arrays["baseline_margin"] = np.array(self.baseline.margin)
        with Path(path).open("wb") as f:
            np.savez_compressed(f, **arrays)

    @classmethod
    def load(cls, path: str | Path, name: str | None = None) -> MLPPolicy:
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                return cls._from_arrays(dict(z.items()), name or p.stem, str(p))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot read policy file {p}: {exc}") from None

    @classmethod
    def _from_arrays(cls, z: dict[str, Any], name: str, origin: str) -> MLPPolicy:
        try:
            version = int(z["encoder_version"])
            activation = str(z["activation"])
            encoding = str(z["encoding"])
            meta = json.loads(str(z["meta_json"]))
        except KeyError as exc:
            raise ConfigError(f"{origin}: not a scheduler policy file (no {exc})") from None
        if version != ENCODER_VERSION:
            raise ConfigError(
                f"{origin}: trained for observation encoder v{version}, this is "
                f"v{ENCODER_VERSION}: retrain it (a3d scheduler train)"
            )
        layers: list[Layer] = []
        while f"layer{len(layers)}_w" in z:
            i = len(layers)
            layers.append((z[f"layer{i}_w"], z[f"layer{i}_b"]))
        baseline = None
        if "baseline_actions" in z:
            try:
                baseline = CoresBaseline(
                    tuple(float(c) for c in z["baseline_cores_upper"]),
                    tuple(int(a) for a in z["baseline_actions"]),
                    float(z["baseline_margin"]),
                )
            except (KeyError, ConfigError) as exc:
                raise ConfigError(f"{origin}: bad cores baseline: {exc}") from None
        return cls(name, layers, activation, encoding, meta, baseline)  # type: ignore[arg-type]


def _relu(
    x: npt.NDArray[np.float32], out: npt.NDArray[np.float32] | None = None
) -> npt.NDArray[np.float32]:
    return np.maximum(x, np.float32(0.0), out=out)


def shipped_policy_path(name: str) -> Path:
    if name not in SHIPPED_POLICIES:
        raise ConfigError(f"no shipped policy {name!r}; shipped: {', '.join(SHIPPED_POLICIES)}")
    res = resources.files("a3d.scheduler") / "data" / f"{name}.npz"
    return Path(str(res))


def load_shipped_policy(name: str) -> MLPPolicy:
    """A trained policy shipped in the package (``a3d``, ``a3d-noeie``, ``a3d-lat``,
    ``a3d-a2c``, ``dqn``)."""
    p = shipped_policy_path(name)
    if not p.is_file():
        raise ConfigError(
            f"the package ships no trained {name!r} policy yet ({p}): train it with "
            "`a3d scheduler train`"
        )
    return MLPPolicy.load(p, name)
