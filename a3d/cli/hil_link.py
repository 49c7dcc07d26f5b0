"""``a3d hil link``: the user-space shaping proxy as a process of its own. Its options
are the fields of :class:`~hil.link.settings.LinkSettings`."""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_options, build
from hil.link.settings import LinkSettings


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "link",
        help="shape a TCP link (drone -> edge) by a bandwidth trace",
        description="A TCP proxy on loopback that forwards the drone's connection to the edge "
        "with the uplink rate of a bandwidth trace, plus delay and loss on both ways.",
    )
    add_options(p, LinkSettings)
    p.set_defaults(func=_cmd_link)


def _cmd_link(ns: argparse.Namespace) -> int:
    from hil.link.settings import run_link

    run_link(build(LinkSettings, ns))
    return 0
