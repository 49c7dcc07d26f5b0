"""``a3d review LOG.mcap``: a flight log in Rerun, laid out for a post-flight review.

The log becomes a Rerun recording (:mod:`a3d.review.recording`: camera, map, summary,
plots, events), which is then opened in the native viewer, served to a browser with
Rerun's web viewer (``--web``, for a ground station reached over SSH), or only written
(``--save``). The viewer used is the one installed with this environment's rerun-sdk
(:mod:`a3d.review.viewer`), the version that reads the recording. The command's options
are the fields of :class:`ReviewSettings`.
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from a3d.flight_log import FlightLogReader
from a3d.options.settings import option
from a3d.options.types import Number, bind_address, input_file, output_file
from a3d.review.recording import FlightRecording, blueprint, record_flight
from a3d.safe_output import check_new_output, publish, temp_name

DEFAULT_BIND = "127.0.0.1"
DEFAULT_PORT = 9090


@dataclass(frozen=True, kw_only=True)
class ReviewSettings:
    log: Path = field(
        metadata=option("the flight's .mcap file", positional=True, type=input_file("flight log"))
    )
    save: Path | None = field(
        default=None,
        metadata=option(
            "write the Rerun recording here (alone: instead of opening a viewer)",
            type=output_file("recording"),
            metavar="OUT.rrd",
        ),
    )
    overwrite: bool = field(
        default=False,
        metadata=option(
            "with --save: replace an existing file (never the log itself)", negatable=False
        ),
    )
    web: bool = field(
        default=False,
        metadata=option(
            "serve the recording with Rerun's web viewer and print its URL (no display needed)",
            negatable=False,
        ),
    )
    bind: str = field(
        default=DEFAULT_BIND,
        metadata=option(
            "with --web: the address to listen on (0.0.0.0 for every interface: anyone "
            "who reaches this machine can then read the flight log)",
            type=bind_address,
        ),
    )
    port: int = field(
        default=DEFAULT_PORT,
        metadata=option(
            "with --web: the web viewer's port; the recording is served on the next one",
            type=Number(lo=1, hi=65534, integer=True),  # the recording takes the next port
        ),
    )
    quiet: bool = field(
        default=False, metadata=option("no progress bar", short="-q", negatable=False)
    )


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


def review(s: ReviewSettings) -> int:
    """``a3d review``: the recording of ``s.log``, opened, served or only written."""
    from a3d.options.types import is_loopback_address
    from a3d.review import viewer as rerun_viewer
    from a3d.signals import sigterm_as_interrupt

    if not s.web and s.save is None:
        rerun_viewer.viewer_executable()  # before the conversion: fail fast, no traceback
    scratch = s.save is None
    out = _scratch(s.log) if s.save is None else s.save
    res = record(s.log, out, quiet=s.quiet, overwrite=scratch or s.overwrite)
    version = rerun_viewer.rerun_version()
    head = f"{s.log}: {res.messages} messages on {len(res.found.counts)} topics"
    if s.web:
        if not is_loopback_address(s.bind):  # as the edge's --insecure on a network warns
            print(
                f"a3d review: WARNING: serving on {s.bind}, which is not loopback: anyone "
                "who can reach this machine can read this flight log; --bind 127.0.0.1 "
                "and ssh -L keep it to you",
                file=sys.stderr,
                flush=True,
            )
        with sigterm_as_interrupt():
            with rerun_viewer.serve_web(out, s.bind, s.port, s.port + 1) as web:
                print(f"{head}; serving it with Rerun {version}'s web viewer:", flush=True)
                print(f"  open {web.url}", flush=True)
                if s.bind == DEFAULT_BIND:
                    print(
                        f"  (from another machine: ssh -L {s.port}:localhost:{s.port} "
                        f"-L {s.port + 1}:localhost:{s.port + 1} THIS_HOST)",
                        flush=True,
                    )
                print("  Ctrl-C to stop", flush=True)
                stopped = rerun_viewer.wait_for_interrupt(web.process)
            if s.save is None:
                out.unlink(missing_ok=True)
        if not stopped:
            raise rerun_viewer.ViewerError("the Rerun web viewer stopped by itself")
        return 0
    if s.save is not None:
        print(f"{head}; wrote {out} (open it with a Rerun {version} viewer: `rerun {out}`)")
        return 0
    pid = rerun_viewer.open_native(out)
    print(f"{head}; opened in the Rerun {version} viewer (pid {pid}, recording {out})")
    return 0
