"""A flight process's background task that cannot fail silently.

The onboard app and the recorder run their loops (decisions, frames, vehicle state, log
topics) as asyncio tasks; an exception in one would otherwise end only that task and
leave the process running without it. A guarded task that fails stops its process with
a reason the user reads: the camera's own message, or the task's name and error.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from typing import Any

from onboard.io.camera import CameraError

log = logging.getLogger(__name__)


def spawn_guarded(
    coro: Coroutine[Any, Any, Any],
    name: str,
    stop: Callable[[str], None],
    tasks: list[asyncio.Task[None]],
) -> asyncio.Task[None]:
    """Start ``coro`` as a task named ``name``, kept in ``tasks``; if it raises (other
    than being cancelled), ``stop`` is called with why."""

    async def guarded() -> None:
        try:
            await coro
        except asyncio.CancelledError:
            raise
        except CameraError as exc:
            stop(f"camera: {exc}")
        except Exception as exc:
            log.exception("%s failed", name)
            stop(f"{name} failed: {exc}")

    task = asyncio.create_task(guarded(), name=name)
    tasks.append(task)
    return task
