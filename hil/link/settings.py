"""The options of ``a3d hil link`` as the fields of :class:`LinkSettings`, and the
process they run: the shaping proxy until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

from a3d.options.settings import default_of, option
from a3d.options.types import (
    COUNT_OR_ZERO,
    FRACTION,
    NON_NEGATIVE_S,
    SEED,
    host_port,
    name_or_text_file,
)
from hil.link.link_model import LinkConfig
from onboard.config import LINK_DELAY_MS
from sim.traces.spec import DEFAULT_TRACE


def _upstream(text: str) -> tuple[str, int]:
    host, port = host_port(text)
    if port == 0:
        raise argparse.ArgumentTypeError(f"the upstream port of {text!r} must be 1-65535")
    return host, port


_upstream.__name__ = "upstream"


@dataclass(frozen=True, kw_only=True)
class LinkSettings:
    listen: tuple[str, int] = field(
        default=("127.0.0.1", 0),
        metadata=option(
            "where the drone connects (default: a free port on 127.0.0.1, printed)",
            type=host_port,
            metavar="HOST:PORT",
        ),
    )
    upstream: tuple[str, int] = field(
        metadata=option("the edge server's address", type=_upstream, metavar="HOST:PORT")
    )
    trace: str = field(
        default=DEFAULT_TRACE,
        metadata=option(
            "trace file, synthetic:NAME|SEED[xSCALE] or const:MBIT",
            type=name_or_text_file("trace file"),
        ),
    )
    trace_offset_s: float = field(
        default=0.0, metadata=option("start this far into the trace", type=NON_NEGATIVE_S)
    )
    t0_ns: int | None = field(
        default=None,
        metadata=option(
            "monotonic time that is trace time 0 (default: now), so several "
            "processes agree on the trace position",
            type=COUNT_OR_ZERO,
        ),
    )
    delay_ms: float = field(
        default=default_of(LinkConfig, "delay_s") * 1000,
        metadata=option("one-way delay", type=LINK_DELAY_MS),
    )
    loss: float = field(
        default=default_of(LinkConfig, "loss_frac"),
        metadata=option("loss fraction 0..1", type=FRACTION),
    )
    seed: int = field(default=0, metadata=option("seed of the loss process", type=SEED))


def run_link(s: LinkSettings) -> None:
    """The proxy of ``s`` until SIGINT or SIGTERM (its port printed once it listens)."""
    import asyncio
    import signal
    import time

    from hil.link.link_model import LinkModel
    from hil.link.shaping_proxy import ShapingProxy
    from sim.traces.spec import resolve_trace

    trace = resolve_trace(s.trace).shifted(s.trace_offset_s)
    cfg = LinkConfig(delay_s=s.delay_ms / 1000, loss_frac=s.loss)

    async def run() -> None:
        proxy = ShapingProxy(
            s.upstream,
            LinkModel(trace, cfg, s.seed),
            LinkModel(None, cfg, s.seed + 1),
            listen=s.listen,
            t0_ns=s.t0_ns if s.t0_ns is not None else time.monotonic_ns(),
        )
        await proxy.start()
        print(
            f"link: listening on {s.listen[0]}:{proxy.port} -> {s.upstream[0]}:"
            f"{s.upstream[1]}, trace {trace.name} (mean {trace.mean_mbit_s():.2f} Mbit/s)",
            flush=True,
        )
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await stop.wait()
        await proxy.close()

    asyncio.run(run())
