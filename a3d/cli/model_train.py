"""``a3d model train``: the recipe (or shards) to a weight set, with the command line's
overrides of the recipe (:mod:`train.nav.recipe`). The options are the fields of
:class:`~train.nav.train_settings.NavTrainSettings`; the training is
:func:`train.nav.commands.train`.
"""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_config_options, add_options, build
from train.nav.train_settings import NavTrainSettings


def register_train(msub: argparse._SubParsersAction[Any]) -> None:
    """The ``a3d model train`` subcommand and its options."""
    tr = msub.add_parser(
        "train",
        help="train (the shipped recipe, or on shards), write curves and a weight set",
        description="Train DroNet+SPP (DroNet's loss and beta schedule, label-balanced "
        "batches, a random resolution per batch, JPEG augmentation) and export the weight "
        "set. Without --data this is a recipe of train.nav.recipe (--preset): frames "
        "rendered as training goes, then DAgger rounds that fly the candidate in virtual "
        "time and train on where it went; the shipped one fine-tunes model v2's weights "
        "(train/nav/weights/v2, or --from-weights). Checkpoints after every epoch, "
        "--resume goes on after an interruption.",
    )
    add_options(tr, NavTrainSettings)
    add_config_options(tr, example="epochs = 30")
    tr.set_defaults(func=_train)


def _train(ns: argparse.Namespace) -> int:
    from train.nav.commands import train

    train(build(NavTrainSettings, ns))
    return 0
