"""``a3d hil link``: the user-space shaping proxy as a process of its own."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import time
from typing import Any

log = logging.getLogger(__name__)


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    from hil.link.trace_spec import DEFAULT_TRACE

    p = sub.add_parser(
        "link",
        help="shape a TCP link (drone -> edge) by a bandwidth trace",
        description="A TCP proxy on loopback that forwards the drone's connection to the edge "
        "with the uplink rate of a bandwidth trace, plus delay and loss on both ways.",
    )
    p.add_argument(
        "--listen",
        type=_hostport,
        default=("127.0.0.1", 0),
        metavar="HOST:PORT",
        help="where the drone connects (default: a free port, printed)",
    )
    p.add_argument(
        "--upstream",
        type=_hostport,
        required=True,
        metavar="HOST:PORT",
        help="the edge server's address",
    )
    p.add_argument(
        "--trace",
        default=DEFAULT_TRACE,
        help=f"trace file, synthetic:NAME|SEED[xSCALE] or const:MBIT (default {DEFAULT_TRACE})",
    )
    p.add_argument(
        "--trace-offset-s", type=float, default=0.0, help="start this far into the trace"
    )
    p.add_argument(
        "--t0-ns",
        type=int,
        default=None,
        help="monotonic time that is trace time 0 (default: now), so several "
        "processes agree on the trace position",
    )
    p.add_argument("--delay-ms", type=float, default=10.0, help="one-way delay (default 10)")
    p.add_argument("--loss", type=float, default=0.0, help="loss fraction 0..1 (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the loss process")
    p.set_defaults(func=_cmd_link)


def _cmd_link(ns: argparse.Namespace) -> int:
    from hil.link.link_model import LinkConfig, LinkModel
    from hil.link.shaping_proxy import ShapingProxy
    from hil.link.trace_spec import resolve_trace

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
