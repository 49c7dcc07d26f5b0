"""``a3d hil link``: the user-space shaping proxy as a process of its own."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import time
from typing import Any

from a3d.options.types import (
    COUNT_OR_ZERO,
    FRACTION,
    NON_NEGATIVE_S,
    SEED,
    host_port,
    name_or_text_file,
)
from onboard.config import LINK_DELAY_MS

log = logging.getLogger(__name__)


def _upstream(text: str) -> tuple[str, int]:
    host, port = host_port(text)
    if port == 0:
        raise argparse.ArgumentTypeError(f"the upstream port of {text!r} must be 1-65535")
    return host, port


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    from sim.traces.spec import DEFAULT_TRACE

    p = sub.add_parser(
        "link",
        help="shape a TCP link (drone -> edge) by a bandwidth trace",
        description="A TCP proxy on loopback that forwards the drone's connection to the edge "
        "with the uplink rate of a bandwidth trace, plus delay and loss on both ways.",
    )
    p.add_argument(
        "--listen",
        type=host_port,
        default=("127.0.0.1", 0),
        metavar="HOST:PORT",
        help="where the drone connects (default: a free port on 127.0.0.1, printed)",
    )
    p.add_argument(
        "--upstream",
        type=_upstream,
        required=True,
        metavar="HOST:PORT",
        help="the edge server's address",
    )
    p.add_argument(
        "--trace",
        default=DEFAULT_TRACE,
        type=name_or_text_file("trace file"),
        help="trace file, synthetic:NAME|SEED[xSCALE] or const:MBIT",
    )
    p.add_argument(
        "--trace-offset-s", type=NON_NEGATIVE_S, default=0.0, help="start this far into the trace"
    )
    p.add_argument(
        "--t0-ns",
        type=COUNT_OR_ZERO,
        default=None,
        help="monotonic time that is trace time 0 (default: now), so several "
        "processes agree on the trace position",
    )
    p.add_argument("--delay-ms", type=LINK_DELAY_MS, default=10.0, help="one-way delay")
    p.add_argument("--loss", type=FRACTION, default=0.0, help="loss fraction 0..1")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the loss process")
    p.set_defaults(func=_cmd_link)


def _cmd_link(ns: argparse.Namespace) -> int:
    from hil.link.link_model import LinkConfig, LinkModel
    from hil.link.shaping_proxy import ShapingProxy
    from sim.traces.spec import resolve_trace

    trace = resolve_trace(ns.trace).shifted(ns.trace_offset_s)
    cfg = LinkConfig(delay_s=ns.delay_ms / 1000, loss_frac=ns.loss)

    async def run() -> None:
        proxy = ShapingProxy(
            ns.upstream,
            LinkModel(trace, cfg, ns.seed),
            LinkModel(None, cfg, ns.seed + 1),
            listen=ns.listen,
            t0_ns=ns.t0_ns if ns.t0_ns is not None else time.monotonic_ns(),
        )
        await proxy.start()
        print(
            f"link: listening on {ns.listen[0]}:{proxy.port} -> {ns.upstream[0]}:"
            f"{ns.upstream[1]}, trace {trace.name} (mean {trace.mean_mbit_s():.2f} Mbit/s)",
            flush=True,
        )
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await stop.wait()
        await proxy.close()

    asyncio.run(run())
    return 0
