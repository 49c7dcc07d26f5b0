"""Inference engines for the navigation model: ONNX Runtime and TorchScript, one interface.

Used by the onboard executor and by the edge server's serving containers::

    engine = load_engine("fastest", threads=1)
    out = engine.infer(frame, 224)          # any-size uint8 gray HxW or BGR HxWx3
    out.steering_rad, out.collision_prob

Each engine owns one preallocated input buffer per resolution; ``infer`` crops, resizes
and scales the frame into it and runs the model on it, so a steady stream of frames
allocates nothing on the way in. Calls are serialised by a lock: one engine is one
sequential model server; use one engine per thread for parallel inference.
"""

from __future__ import annotations

import io
import threading
import time
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from a3d.engine_kinds import DEFAULT_ENGINE_KIND
from a3d.engine_kinds import ENGINE_KINDS as ENGINE_KINDS  # re-exported
from a3d.errors import ConfigError, InputError
from a3d.nav.artifacts import TORCHSCRIPT_NAME, WeightSet, load_weight_set, onnx_name
from a3d.nav.preprocess import (
    F32Array,
    Preprocessor,
    check_image,
    check_resolution,
)

EngineKind = Literal["onnx", "torchscript", "fastest"]


@dataclass(frozen=True, slots=True)
class NavOutput:
    """One decision of the model: steering in radians (right positive), P(collision)."""

    steering_rad: float
    collision_prob: float


class NavEngine(ABC):
    """Batch-1 inference at the weight set's resolutions (112, 224 and 448 px for the
    project's models; 200 px for the original DroNet) behind one interface."""

    kind: str

    def __init__(
        self, weights: WeightSet, threads: int, resolutions_px: tuple[int, ...] | None
    ) -> None:
        if threads < 1:
            raise ConfigError(f"threads must be >= 1, got {threads}")
        offered = weights.resolutions_px
        resolutions_px = offered if resolutions_px is None else resolutions_px
        for r in resolutions_px:
            check_resolution(r, offered)
        self.weights = weights
        self.threads = threads
        self.resolutions_px = tuple(resolutions_px)
        self.crop = weights.crop
        self._pre = {r: Preprocessor(r, self.crop, offered) for r in self.resolutions_px}
        self._lock = threading.Lock()

    def served_px(self, requested_px: int) -> int:
        """The resolution a request for ``requested_px`` (a scheduler action's) runs at:
        itself, or a single-resolution weight set's own
        (:meth:`~a3d.nav.artifacts.WeightSet.resolution_note` says so in words)."""
        return self.weights.served_resolution_px(requested_px)

    def infer(self, image: np.ndarray, resolution_px: int) -> NavOutput:
        """Run on a frame of any size: the weight set's crop, grayscale, resize to
        ``resolution_px`` (a frame already that size is taken as the model's input)."""
        r = check_resolution(resolution_px, self.resolutions_px)
        with self._lock:
            self._pre[r].prepare(image)
            return self._run(r)

    def infer_resized(self, image: np.ndarray) -> NavOutput:
        """Run on a frame already at one of the resolutions (``r x r``, gray or BGR)."""
        img = check_image(image)
        h, w = img.shape[:2]
        if h != w or h not in self.resolutions_px:
            raise InputError(
                f"image is {w}x{h} px; infer_resized needs a square frame at one of "
                f"{list(self.resolutions_px)} px (use infer() to resize)"
            )
        with self._lock:
            self._pre[h].prepare_resized(img)
            return self._run(h)

    def input_buffer(self, resolution_px: int) -> F32Array:
        """The preallocated ``(1, 1, r, r)`` float32 input the engine reads (for tests)."""
        return self._pre[check_resolution(resolution_px, self.resolutions_px)].input

    @abstractmethod
    def _run(self, resolution_px: int) -> NavOutput:
        """Run the model on the prepared buffer of ``resolution_px``."""

    def close(self) -> None:  # noqa: B027  (an optional hook, not every runtime needs it)
        """Release the runtime's resources."""

    def __enter__(self) -> NavEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> str:
        return f"{self.kind} engine, {self.threads} thread(s), {self.weights.describe()}"


def ort_session_options(threads: int, spinning: bool = False) -> Any:
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    # Spinning workers keep a core busy between frames; on a drone's companion computer
    # and on a shared edge the other processes need it more than we save by spinning.
    so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    so.log_severity_level = 3
    return so


class OnnxEngine(NavEngine):
    """ONNX Runtime, one static-shape session per resolution, I/O bound once."""

    kind = "onnx"

    def __init__(
        self,
        weights: WeightSet,
        threads: int = 1,
        resolutions_px: tuple[int, ...] | None = None,
        spinning: bool = False,
    ) -> None:
        super().__init__(weights, threads, resolutions_px)
        import onnxruntime as ort

        self._sessions: dict[int, Any] = {}
        self._bindings: dict[int, Any] = {}
        self._outputs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for r in self.resolutions_px:
            data = weights.onnx_bytes(r)
            try:
                sess = ort.InferenceSession(
                    data, ort_session_options(threads, spinning), providers=["CPUExecutionProvider"]
                )
            except Exception as exc:  # ORT raises its own pybind exception types
                raise ConfigError(
                    f"model file {weights.path_of(onnx_name(r))} cannot be loaded by "
                    f"ONNX Runtime: {exc}"
                ) from exc
            inputs = sess.get_inputs()
            if len(inputs) != 1 or list(inputs[0].shape) != [1, 1, r, r]:
                raise ConfigError(
                    f"model file {weights.path_of(onnx_name(r))} expects input "
                    f"{[i.shape for i in inputs]}, not [1, 1, {r}, {r}]"
                )
            steer = np.zeros((1, 1), np.float32)
            coll = np.zeros((1, 1), np.float32)
            binding = sess.io_binding()
            # The OrtValue shares the preprocessor's numpy buffer: no copy per frame.
            binding.bind_ortvalue_input(
                inputs[0].name, ort.OrtValue.ortvalue_from_numpy(self._pre[r].input)
            )
            names = [o.name for o in sess.get_outputs()]
            for name, buf in zip(names, (steer, coll), strict=True):
                binding.bind_output(name, "cpu", 0, np.float32, [1, 1], buf.ctypes.data)
            self._sessions[r] = sess
            self._bindings[r] = binding
            self._outputs[r] = (steer, coll)

    def _run(self, resolution_px: int) -> NavOutput:
        self._sessions[resolution_px].run_with_iobinding(self._bindings[resolution_px])
        steer, coll = self._outputs[resolution_px]
        return NavOutput(float(steer[0, 0]), float(coll[0, 0]))

    def close(self) -> None:
        self._bindings.clear()
        self._sessions.clear()


class TorchScriptEngine(NavEngine):
    """TorchScript: frozen, ``optimize_for_inference``, channels-last; one module, all sizes.

    ``torch.set_num_threads`` is process-wide, so ``threads`` applies to every torch
    computation of the process.
    """

    kind = "torchscript"

    def __init__(
        self,
        weights: WeightSet,
        threads: int = 1,
        resolutions_px: tuple[int, ...] | None = None,
    ) -> None:
        super().__init__(weights, threads, resolutions_px)
        import torch

        torch.set_num_threads(threads)
        data = weights.torchscript_bytes()
        with warnings.catch_warnings():
            # torch marks the TorchScript API deprecated; it is still the one that
            # freezes, folds BatchNorm and picks oneDNN kernels for a static model.
            warnings.simplefilter("ignore", DeprecationWarning)
            try:
                module = torch.jit.load(  # type: ignore[no-untyped-call]
                    io.BytesIO(data), map_location="cpu"
                )
            except Exception as exc:  # torch raises RuntimeError or zip errors
                raise ConfigError(
                    f"model file {weights.path_of(TORCHSCRIPT_NAME)} is not a TorchScript "
                    f"module: {exc}"
                ) from exc
            module = module.eval().to(memory_format=torch.channels_last)
            frozen = torch.jit.freeze(module)
            self._module = torch.jit.optimize_for_inference(frozen)
        self._inputs = {
            r: torch.from_numpy(self._pre[r].input).contiguous(memory_format=torch.channels_last)
            for r in self.resolutions_px
        }
        for r, t in self._inputs.items():
            # A copy here would silently detach the engine from its buffer.
            if t.data_ptr() != self._pre[r].input.ctypes.data:
                raise RuntimeError("channels-last view of the input buffer is not a view")
        self._torch = torch
        with torch.inference_mode():
            for r in self.resolutions_px:  # the first call of each shape compiles kernels
                self._module(self._inputs[r])

    def _run(self, resolution_px: int) -> NavOutput:
        with self._torch.inference_mode():
            steer, coll = self._module(self._inputs[resolution_px])
        return NavOutput(float(steer[0, 0]), float(coll[0, 0]))


def _median_latency_s(engine: NavEngine, resolution_px: int, runs: int) -> float:
    frame = np.random.default_rng(0).integers(0, 256, (resolution_px, resolution_px), np.uint8)
    for _ in range(3):
        engine.infer_resized(frame)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        engine.infer_resized(frame)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


class FastestEngine(NavEngine):
    """Times both engines on this machine at load and serves each resolution with the
    faster one (ONNX Runtime alone if torch is not installed)."""

    kind = "fastest"

    def __init__(
        self,
        weights: WeightSet,
        threads: int = 1,
        resolutions_px: tuple[int, ...] | None = None,
        calibration_runs: int = 15,
    ) -> None:
        super().__init__(weights, threads, resolutions_px)
        resolutions_px = self.resolutions_px
        candidates: list[NavEngine] = [OnnxEngine(weights, threads, resolutions_px)]
        try:
            import torch  # noqa: F401
        except ImportError:
            pass
        else:
            candidates.append(TorchScriptEngine(weights, threads, resolutions_px))
        self.choice: dict[int, NavEngine] = {}
        self.calibration_s: dict[int, dict[str, float]] = {}
        for r in self.resolutions_px:
            timings = {e.kind: _median_latency_s(e, r, calibration_runs) for e in candidates}
            self.calibration_s[r] = timings
            self.choice[r] = min(candidates, key=lambda e: timings[e.kind])
        self._candidates = candidates

    def infer(self, image: np.ndarray, resolution_px: int) -> NavOutput:
        r = check_resolution(resolution_px, self.resolutions_px)
        return self.choice[r].infer(image, r)

    def infer_resized(self, image: np.ndarray) -> NavOutput:
        img = check_image(image)
        r = img.shape[0]
        if img.shape[0] != img.shape[1] or r not in self.choice:
            return super().infer_resized(img)  # raises the InputError
        return self.choice[r].infer_resized(img)

    def input_buffer(self, resolution_px: int) -> F32Array:
        r = check_resolution(resolution_px, self.resolutions_px)
        return self.choice[r].input_buffer(r)

    def _run(self, resolution_px: int) -> NavOutput:
        return self.choice[resolution_px]._run(resolution_px)

    def close(self) -> None:
        for e in self._candidates:
            e.close()

    def describe(self) -> str:
        picks = ", ".join(f"{r}px: {e.kind}" for r, e in self.choice.items())
        return f"fastest engine ({picks}), {self.threads} thread(s), {self.weights.describe()}"


def load_engine(
    kind: str = DEFAULT_ENGINE_KIND,
    threads: int = 1,
    weights_dir: str | Path | None = None,
    resolutions_px: tuple[int, ...] | None = None,
) -> NavEngine:
    """Load the shipped model (or the weight set in ``weights_dir``) into an engine, for
    ``resolutions_px`` (default: every resolution the weight set offers)."""
    weights = load_weight_set(weights_dir)
    if resolutions_px is None:
        resolutions_px = weights.resolutions_px
    missing = [r for r in resolutions_px if r not in weights.resolutions_px]
    if missing:
        raise ConfigError(f"weight set {weights.root} has no export for {missing} px")
    if kind == "onnx":
        return OnnxEngine(weights, threads, resolutions_px)
    if kind == "torchscript":
        return TorchScriptEngine(weights, threads, resolutions_px)
    if kind == "fastest":
        return FastestEngine(weights, threads, resolutions_px)
    raise ConfigError(f"unknown engine kind {kind!r}; choose one of {list(ENGINE_KINDS)}")
