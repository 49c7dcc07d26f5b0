"""An asyncio event loop in virtual time, for tests of the async shells.

The loop's clock jumps to the next timer whenever nothing is ready to run, so a 60 s
flight-controller scenario takes milliseconds and is exactly repeatable: sleeps,
``wait_for`` timeouts and deadlines all see virtual time. I/O from other threads
(``call_soon_threadsafe``) is still delivered; a loop with no timer left blocks on it
in real time. Code under test reads the same time through :class:`LoopClock`.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import selectors
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


class _VirtualSelector(selectors.DefaultSelector):
    def __init__(self) -> None:
        super().__init__()
        self.loop: VirtualTimeLoop | None = None

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        ready = super().select(0)
        if ready or timeout == 0:
            return ready
        if timeout is None:  # no timer at all: only another thread can wake us
            return super().select(None)
        assert self.loop is not None
        self.loop.advance(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    def __init__(self, start_s: float = 1000.0) -> None:
        selector = _VirtualSelector()
        super().__init__(selector)
        selector.loop = self
        self._now_s = start_s

    def time(self) -> float:
        return self._now_s

    def advance(self, dt_s: float) -> None:
        self._now_s += max(0.0, dt_s)


class LoopClock:
    """The running loop's time as an a3d Clock (monotonic nanoseconds)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def now_ns(self) -> int:
        return round(self._loop.time() * 1e9)


class InlineExecutor(concurrent.futures.Executor):
    """A thread pool stand-in that runs the work at once, in the caller's thread.

    Work on a real thread takes real time, during which a virtual-time loop with timers
    pending jumps on to them: the work's virtual duration would depend on the machine.
    Run inline, it takes no virtual time (a profile's padding then sets the latency)."""

    def submit(
        self, fn: Callable[..., T], /, *args: Any, **kwargs: Any
    ) -> concurrent.futures.Future[T]:
        f: concurrent.futures.Future[T] = concurrent.futures.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            f.set_exception(exc)
        return f


def run_virtual(main: Coroutine[Any, Any, T], start_s: float = 1000.0) -> T:
    """asyncio.run() in virtual time."""
    loop = VirtualTimeLoop(start_s)
    try:
        return loop.run_until_complete(main)
    finally:
        loop.close()
