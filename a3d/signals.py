"""SIGTERM as Ctrl-C: one way to stop a command, whoever asks (a terminal, systemd,
``kill``, a study's driver), so a flight stopped either way lands, ends its children,
writes its summary and removes its temporary files."""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator

log = logging.getLogger(__name__)


class Terminated(KeyboardInterrupt):
    """A SIGTERM, raised where Ctrl-C's KeyboardInterrupt would be."""


def interrupt_name(exc: BaseException) -> str:
    """How the user stopped the command, in words: ``Ctrl-C`` or ``SIGTERM``."""
    return "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Inside: the first SIGTERM raises :class:`Terminated` (a KeyboardInterrupt), and
    any later one is ignored, so the shutdown it started is not itself cut short."""
    raised = False

    def stop(_sig: int, _frame: object) -> None:
        nonlocal raised
        if raised:
            log.warning("SIGTERM again: already shutting down")
            return
        raised = True
        raise Terminated

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class StopRequest:
    """Set by :func:`stop_requests`: why the user asked to stop (None: not asked)."""

    def __init__(self) -> None:
        self.why: str | None = None


@contextlib.contextmanager
def stop_requests() -> Iterator[StopRequest]:
    """Inside: Ctrl-C and SIGTERM set ``why`` instead of raising, so a loop that checks
    it between its steps ends cleanly (never in the middle of writing a log); a second
    Ctrl-C raises KeyboardInterrupt. Outside the main thread (a Ray task) signals cannot
    be caught: nothing is installed."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def on_signal(sig: int, _frame: object) -> None:
        if request.why is not None and sig == signal.SIGINT:
            raise KeyboardInterrupt
        request.why = request.why or ("SIGTERM" if sig == signal.SIGTERM else "Ctrl-C")

    # a signal this process ignores (a study's worker ignores Ctrl-C) stays ignored
    wanted = [s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) != signal.SIG_IGN]
    previous = {s: signal.signal(s, on_signal) for s in wanted}
    try:
        yield request
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
