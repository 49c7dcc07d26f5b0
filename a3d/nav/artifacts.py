"""The shipped model files and their manifest.

A weight set is a folder with ``manifest.json`` naming its files (state dict,
TorchScript, one ONNX graph per resolution) with their SHA-256, the network they hold
(``architecture``: DroNet-SPP, or the original DroNet's flatten head) and the crop its
input takes (``crop``: :mod:`a3d.nav.preprocess`); both default to the project's. The
default set lives inside the package (``a3d/nav/weights/``) and is read through
``importlib.resources``, so ``pip install`` carries it and nothing is ever downloaded. A
truncated or edited file is caught by its checksum before any parser sees it, and
reported by name.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError, InputError
from a3d.nav.preprocess import CENTRE_SQUARE, CROPS

ARCH_DRONET_SPP = "dronet-spp"
ARCH_DRONET = "dronet"
ARCHITECTURES: tuple[str, ...] = (ARCH_DRONET_SPP, ARCH_DRONET)
MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = 1
STATE_DICT_NAME = "dronet_spp.state.pt"
TORCHSCRIPT_NAME = "dronet_spp.ts.pt"


def onnx_name(resolution_px: int) -> str:
    return f"dronet_spp_{resolution_px}.onnx"


def default_weights_dir() -> Traversable:
    return resources.files("a3d.nav").joinpath("weights")


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class WeightSet:
    """A folder of model files described by its manifest."""

    root: Traversable | Path
    manifest: dict[str, Any] = field(repr=False)

    @property
    def trained(self) -> bool:
        return bool(self.manifest.get("trained", False))

    @property
    def resolutions_px(self) -> tuple[int, ...]:
        return tuple(int(r) for r in self.manifest["resolutions_px"])

    @property
    def architecture(self) -> str:
        return str(self.manifest.get("architecture", ARCH_DRONET_SPP))

    @property
    def crop(self) -> str:
        return str(self.manifest.get("crop", CENTRE_SQUARE))

    def served_resolution_px(self, requested_px: int) -> int:
        """The resolution this set runs a request for ``requested_px`` at (see
        :func:`served_resolution_px`)."""
        return served_resolution_px(requested_px, self.resolutions_px, str(self.root))

    def resolution_note(self) -> str | None:
        """One line for a single-resolution set: what the scheduler's actions become."""
        if len(self.resolutions_px) != 1:
            return None
        (r,) = self.resolutions_px
        return (
            f"weight set {self.root} serves {r} px only ({self.crop} crop): every "
            f"scheduler action runs at {r} px; an action's resolution chooses nothing, its "
            "place (onboard/edge) and JPEG quality still hold (the decision's action keeps "
            f"the scheduler's choice; latency is the profiles' at {r} px, interpolated "
            "between the measured resolutions)"
        )

    def log_metadata(self, named: str | Path | None) -> dict[str, str]:
        """What a flight log records of the model it flew: the folder it was named by
        (``shipped`` for the default) and its input (resolutions and crop, or the
        single-resolution note), so a replay loads the same set and a reader sees at
        which resolution the actions really ran."""
        return {
            "weights": str(named) if named is not None else "shipped",
            "model_input": self.resolution_note()
            or f"{', '.join(map(str, self.resolutions_px))} px, {self.crop} crop",
        }

    def describe(self) -> str:
        return f"{self.root} ({'trained' if self.trained else 'UNTRAINED'} weights)"

    def _read(self, name: str) -> bytes:
        files: dict[str, Any] = self.manifest["files"]
        if name not in files:
            raise ConfigError(f"{self.root / MANIFEST_NAME}: lists no file {name!r}")
        path = self.root / name
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise ConfigError(f"model file {path} cannot be read: {exc}") from exc
        expected = files[name]["sha256"]
        actual = sha256_hex(data)
        if actual != expected:
            raise ConfigError(
                f"model file {path} is corrupt: sha256 {actual[:12]}..., "
                f"manifest says {expected[:12]}... (re-export with `a3d model export`)"
            )
        return data

    def verify(self) -> list[str]:
        """Read every file the manifest lists through the load-time check (size and
        SHA-256); their names, in manifest order. A ConfigError names the first bad one."""
        files: dict[str, Any] = self.manifest["files"]
        for name, entry in files.items():
            size = entry.get("bytes") if isinstance(entry, dict) else None
            data = self._read(name)
            if size is not None and len(data) != int(size):  # only a forged sha gets here
                raise ConfigError(
                    f"model file {self.root / name} has {len(data)} bytes, manifest says {size}"
                )
        return list(files)

    def path_of(self, name: str) -> str:
        return str(self.root / name)

    def state_dict_bytes(self) -> bytes:
        return self._read(STATE_DICT_NAME)

    def torchscript_bytes(self) -> bytes:
        return self._read(TORCHSCRIPT_NAME)

    def onnx_bytes(self, resolution_px: int) -> bytes:
        return self._read(onnx_name(resolution_px))


def served_resolution_px(requested_px: int, offered_px: tuple[int, ...], name: str = "") -> int:
    """The resolution a weight set offering ``offered_px`` runs a request at: the one
    asked for when offered; a single-resolution set's own for any request (its one
    resolution is all it can take, and a caller logs that it said so); else an
    InputError naming what the set offers."""
    if requested_px in offered_px:
        return requested_px
    if len(offered_px) == 1:
        return offered_px[0]
    raise InputError(
        f"weight set {name or '?'} offers {list(offered_px)} px, not {requested_px} px"
    )


def write_manifest(directory: Path, manifest: dict[str, Any]) -> None:
    """A weight set's manifest into ``directory`` (the one format every writer uses)."""
    (directory / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")


def load_weight_set(directory: str | Path | None = None) -> WeightSet:
    """Open the shipped weight set, or the one in ``directory``."""
    root: Traversable | Path = default_weights_dir() if directory is None else Path(directory)
    manifest_path = root / MANIFEST_NAME
    try:
        text = manifest_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"model manifest {manifest_path} cannot be read: {exc}") from exc
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"model manifest {manifest_path} is not valid JSON (line {exc.lineno}): {exc.msg}"
        ) from exc
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise ConfigError(
            f"model manifest {manifest_path}: expected an object with format {MANIFEST_FORMAT}"
        )
    for key in ("files", "resolutions_px"):
        if key not in manifest:
            raise ConfigError(f"model manifest {manifest_path}: missing key {key!r}")
    ws = WeightSet(root, manifest)
    if ws.architecture not in ARCHITECTURES:
        raise ConfigError(
            f"model manifest {manifest_path}: architecture {ws.architecture!r} is not one of "
            f"{list(ARCHITECTURES)}"
        )
    if ws.crop not in CROPS:
        raise ConfigError(
            f"model manifest {manifest_path}: crop {ws.crop!r} is not one of {list(CROPS)}"
        )
    return ws


def load_model(directory: str | Path | None = None) -> Any:
    """The network of a weight set (a :class:`~a3d.nav.model.DroNetSPP`, or the original
    :class:`~a3d.nav.dronet.DroNet` for ``architecture: dronet``), in eval mode."""
    import io

    import torch

    from a3d.nav.dronet import DroNet
    from a3d.nav.model import DroNetSPP

    ws = load_weight_set(directory)
    data = ws.state_dict_bytes()
    cls = DroNet if ws.architecture == ARCH_DRONET else DroNetSPP
    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        model = cls()
        model.load_state_dict(state)
    except Exception as exc:  # torch raises many types for a bad pickle/zip
        raise ConfigError(
            f"model file {ws.path_of(STATE_DICT_NAME)} is not a {cls.__name__} state dict: {exc}"
        ) from exc
    return model.eval()
