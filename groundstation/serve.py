"""``a3d edge serve``'s process: the edge server until SIGINT/SIGTERM, then shut down in
order (every cgroup freed)."""

from __future__ import annotations

import asyncio
import logging

from groundstation.config import EdgeServerConfig

_log = logging.getLogger("groundstation.server")


async def serve(config: EdgeServerConfig) -> None:
    """Start, serve until SIGINT/SIGTERM, shut down in order (every cgroup freed)."""
    import signal

    from groundstation.server import EdgeServer

    server = EdgeServer(config)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()

    def on_signal(sig: signal.Signals) -> None:
        if stop.is_set():
            _log.warning("%s again: already stopping", sig.name)
            return
        _log.info("%s: shutting down", sig.name)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal, sig)
    try:
        await server.start()
        await server.serve_until(stop)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await server.stop()


def run_server(config: EdgeServerConfig) -> int:
    asyncio.run(serve(config))
    return 0
