"""``a3d review LOG.mcap``: a flight log in Rerun, laid out for a post-flight review.

The log becomes a Rerun recording (:mod:`a3d.review.recording`: camera, map, summary,
plots, events), which is then opened in the native viewer, served to a browser with
Rerun's web viewer (``--web``, for a ground station reached over SSH), or only written
(``--save``). The viewer used is the one installed with this environment's rerun-sdk
(:mod:`a3d.review.viewer`), the version that reads the recording.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from a3d.flight_log import FlightLogReader
from a3d.log_channels import MAP_ATTACHMENT
from a3d.review.recording import FlightRecording, blueprint, record_flight
from a3d.safe_output import check_new_output, publish, temp_name

DEFAULT_BIND = "127.0.0.1"
DEFAULT_PORT = 9090

__all__ = ["MAP_ATTACHMENT", "ReviewResult", "record", "register"]


@dataclass(frozen=True)
class ReviewResult:
    path: Path  # the recording written
    found: FlightRecording

    @property
    def messages(self) -> int:
        return sum(self.found.counts.values())


def record(
    log_path: str | Path, out: str | Path, *, quiet: bool = False, overwrite: bool = False
) -> ReviewResult:
    """Write the review recording of ``log_path`` to the ``.rrd`` file ``out``: never onto
    the log itself, onto an existing file only with ``overwrite``, and whole or not at
    all (through a temporary file beside it)."""
    import rerun as rr

    out = check_new_output(out, "recording", overwrite=overwrite, inputs=[log_path], flag="--save")
    reader = FlightLogReader(log_path)
    rec = rr.RecordingStream("a3d_review", recording_id=Path(log_path).stem)
    # Everything is logged before the file sink exists (Rerun buffers it), because the
    # layout depends on what the log holds.
    found = record_flight(rec, rr, reader, quiet=quiet)
    out.parent.mkdir(parents=True, exist_ok=True)
    temp = temp_name(out, f"{os.getpid()}.rrd")
    try:
        rec.save(str(temp), default_blueprint=blueprint(found))
        rec.flush()
        rec.disconnect()
        publish(temp, out, overwrite=overwrite)
    finally:
        temp.unlink(missing_ok=True)
    return ReviewResult(out, found)


def _scratch(log: Path) -> Path:
    """Our own file for a recording only shown (replaced by the next review of the log)."""
    return Path(tempfile.gettempdir()) / f"a3d-review-{log.stem}.rrd"


def _cmd_review(ns: argparse.Namespace) -> int:
    from a3d.options.types import is_loopback_address
    from a3d.review import viewer as rerun_viewer
    from a3d.signals import sigterm_as_interrupt

    if not ns.web and ns.save is None:
        rerun_viewer.viewer_executable()  # before the conversion: fail fast, no traceback
    scratch = ns.save is None
    out = _scratch(ns.log) if scratch else ns.save
    res = record(ns.log, out, quiet=ns.quiet, overwrite=scratch or ns.overwrite)
    version = rerun_viewer.rerun_version()
    head = f"{ns.log}: {res.messages} messages on {len(res.found.counts)} topics"
    if ns.web:
        if not is_loopback_address(ns.bind):  # as the edge's --insecure on a network warns
            print(
                f"a3d review: WARNING: serving on {ns.bind}, which is not loopback: anyone "
                "who can reach this machine can read this flight log; --bind 127.0.0.1 "
                "and ssh -L keep it to you",
                file=sys.stderr,
                flush=True,
            )
        with sigterm_as_interrupt():
            with rerun_viewer.serve_web(out, ns.bind, ns.port, ns.port + 1) as web:
                print(f"{head}; serving it with Rerun {version}'s web viewer:", flush=True)
                print(f"  open {web.url}", flush=True)
                if ns.bind == DEFAULT_BIND:
                    print(
                        f"  (from another machine: ssh -L {ns.port}:localhost:{ns.port} "
                        f"-L {ns.port + 1}:localhost:{ns.port + 1} THIS_HOST)",
                        flush=True,
                    )
                print("  Ctrl-C to stop", flush=True)
                stopped = rerun_viewer.wait_for_interrupt(web.process)
            if ns.save is None:
                out.unlink(missing_ok=True)
        if not stopped:
            raise rerun_viewer.ViewerError("the Rerun web viewer stopped by itself")
        return 0
    if ns.save is not None:
        print(f"{head}; wrote {out} (open it with a Rerun {version} viewer: `rerun {out}`)")
        return 0
    pid = rerun_viewer.open_native(out)
    print(f"{head}; opened in the Rerun {version} viewer (pid {pid}, recording {out})")
    return 0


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
    from a3d.options.types import Number, bind_address, input_file, output_file

    p.add_argument("log", type=input_file("flight log"), help="the flight's .mcap file")
    p.add_argument(
        "--save",
        type=output_file("recording"),
        metavar="OUT.rrd",
        help="write the Rerun recording here (alone: instead of opening a viewer)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="with --save: replace an existing file (never the log itself)",
    )
    p.add_argument(
        "--web",
        action="store_true",
        help="serve the recording with Rerun's web viewer and print its URL (no display needed)",
    )
    p.add_argument(
        "--bind",
        default=DEFAULT_BIND,
        type=bind_address,
        help="with --web: the address to listen on (0.0.0.0 for every interface: anyone "
        "who reaches this machine can then read the flight log)",
    )
    p.add_argument(
        "--port",
        type=Number(lo=1, hi=65534, integer=True),  # the recording takes the next port
        default=DEFAULT_PORT,
        help="with --web: the web viewer's port; the recording is served on the next one",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_review)
