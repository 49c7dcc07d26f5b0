"""How a command prints its result: the options that many commands share and that are
no setting of what they run (a flight's spec does not change with ``--json``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from a3d.options.settings import option


@dataclass(frozen=True)
class Output:
    """``add_options(p, Output, skip=..., helps=...)`` beside a command's own settings."""

    json: bool = field(default=False, metadata=option("print the result as JSON", negatable=False))
    quiet: bool = field(default=False, metadata=option("no progress bar", negatable=False))
