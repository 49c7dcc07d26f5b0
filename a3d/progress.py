"""Progress bars for the commands that run longer than a few seconds.

One rule for every command: a bar with a rate and an ETA on stderr when stderr is a
terminal, nothing at all when it is not (CI logs, pipes, ``--json`` consumers) or when
the user asked for ``--quiet``. Numbers that matter are printed by the command itself;
the bar only says how far it is.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


def progress_bar(
    total: float | None,
    desc: str,
    *,
    unit: str = "it",
    quiet: bool = False,
    **kwargs: Any,
) -> tqdm[Any]:
    """A tqdm bar that is off when stderr is not a terminal or ``quiet`` is set.

    Use as a context manager and call ``update(n)``; ``set_postfix`` shows live values
    (loss, QoN) next to the ETA.
    """
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=quiet or not sys.stderr.isatty(),
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
        **kwargs,
    )
