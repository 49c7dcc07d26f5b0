"""``a3d model ...``: dataset, export and evaluation of the navigation model (training:
:mod:`a3d.cli.model_train`).

The options are the fields of the settings in :mod:`train.nav.settings`; what each
command does is :mod:`train.nav.commands` (making data and evaluating need the simulated
world; the model itself and its engines are in ``a3d.nav``). Heavy imports (torch, the
renderer) happen inside the handlers so that ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_config_options, add_options, build
from train.nav.settings import (
    DatasetSettings,
    EvalSettings,
    ExportSettings,
    FlightCheckSettings,
    ImportDronetSettings,
    InfoSettings,
)


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "model",
        help="the navigation model: make data, train, export, evaluate",
        description="The DroNet + SPP navigation model (a3d.nav): data, training, evaluation.",
    )
    msub = p.add_subparsers(dest="model_command", metavar="MODEL_COMMAND", required=True)

    info = msub.add_parser(
        "info",
        help="describe a weight set and verify its files (default: the shipped one)",
        description="Describe a weight set and check every file against its manifest "
        "(SHA-256, size): exit 2 when one is missing, truncated or edited.",
    )
    add_options(info, InfoSettings)
    info.set_defaults(func=_info)

    imp = msub.add_parser(
        "import-dronet",
        help="the original DroNet's Keras weights (.h5) as a weight set (default: the "
        "published ones, shipped)",
        description="Port DroNet's Keras 2 HDF5 weights (Loquercio et al. 2018; the "
        "published real-world ones ship with a3d, MIT licence) into a weight set the stack "
        "serves: state dict, TorchScript and ONNX at 200 px, DroNet's crop, a manifest "
        "with their hashes. The steering is negated to the project's right-positive "
        "convention (DroNet's positive is a turn to the left).",
    )
    add_options(imp, ImportDronetSettings)
    imp.set_defaults(func=_import_dronet)

    ds = msub.add_parser(
        "dataset",
        help="training/validation shards: rendered from generated routes, or from flight logs",
        description="Render .npz shards (448 px grayscale frames + labels) from seeded "
        "generated routes. Validation uses other seeds; the shipped routes stay held out. "
        "With --from-log, label the frames of flight logs instead.",
    )
    from train.nav.settings import FROM_LOGS, FROM_LOGS_NOTE

    add_options(ds, DatasetSettings, {FROM_LOGS: ds.add_argument_group(FROM_LOGS, FROM_LOGS_NOTE)})
    add_config_options(ds, example="train_frames = 4000")
    ds.set_defaults(func=_dataset)

    from a3d.cli.model_train import register_train

    register_train(msub)

    ex = msub.add_parser(
        "export",
        help="re-export TorchScript/ONNX from a weight set's state dict",
        description="Re-export a weight set (e.g. after a runtime upgrade) from its state dict.",
    )
    add_options(ex, ExportSettings)
    ex.set_defaults(func=_export)

    ev = msub.add_parser(
        "eval",
        help="accuracy for every resolution x JPEG quality on held-out routes",
        description="Steering RMSE/EVA and collision accuracy/F1 for the weight set's "
        "resolutions (112/224/448 px; 200 for the original DroNet) x {raw, JPEG 95, 60, "
        "10}. Frames are rendered on the fly from held-out routes "
        "(or read from --data shards); nothing is downloaded.",
    )
    add_options(ev, EvalSettings)
    add_config_options(ev, example="frames = 500")
    ev.set_defaults(func=_eval)

    fc = msub.add_parser(
        "flight-check",
        help="compare a flight's decisions with the geometric labels along it",
        description="For every /nav/decision of a HIL flight log, the steering label "
        "(sim.world.labels) at the true pose (/sim/vehicle_pose) when its frame was "
        "captured: RMSE by |label| and the mean prediction/label ratio (below 1: the "
        "model under-steers), and with --each-decision the whole flight decision by "
        "decision.",
    )
    add_options(fc, FlightCheckSettings)
    fc.set_defaults(func=_flight_check)


def _info(ns: argparse.Namespace) -> int:
    from train.nav.commands import info

    info(build(InfoSettings, ns))
    return 0


def _import_dronet(ns: argparse.Namespace) -> int:
    from train.nav.commands import import_dronet

    import_dronet(build(ImportDronetSettings, ns))
    return 0


def _dataset(ns: argparse.Namespace) -> int:
    from train.nav.commands import dataset

    dataset(build(DatasetSettings, ns))
    return 0


def _export(ns: argparse.Namespace) -> int:
    from train.nav.commands import export

    export(build(ExportSettings, ns))
    return 0


def _eval(ns: argparse.Namespace) -> int:
    from train.nav.commands import evaluate

    evaluate(build(EvalSettings, ns))
    return 0


def _flight_check(ns: argparse.Namespace) -> int:
    from train.nav.commands import flight_check

    flight_check(build(FlightCheckSettings, ns))
    return 0


def main_dataset(argv: list[str]) -> int:
    """``a3d model dataset ARGV`` from Python (used by scripts/train_model.py)."""
    from a3d.cli import main

    return main(["model", "dataset", *argv])
