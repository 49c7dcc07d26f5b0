"""``a3d review LOG.mcap``: a flight log in Rerun (:mod:`a3d.review.session`). The
options are the fields of :class:`~a3d.review.session.ReviewSettings`."""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_options, build
from a3d.review.session import ReviewSettings


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "review",
        help="open a flight log (MCAP) in Rerun",
        description="Open a flight log in Rerun with a layout for post-flight review: the "
        "camera with steering, a map with the route, trajectory and a drone marker on the "
        "timeline, the flight's summary, steering against ground truth and the other "
        "quantities each on its own plot, and the events (actions, fallbacks, mode "
        "changes). Without --web or --save it opens the native viewer, which needs a "
        "display.",
    )
    add_options(p, ReviewSettings)
    p.set_defaults(func=_cmd_review)


def _cmd_review(ns: argparse.Namespace) -> int:
    from a3d.review.session import review

    return review(build(ReviewSettings, ns))
