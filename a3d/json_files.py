"""Reading the JSON files the stack ships or a user passes, with errors a user can act on.

Every loader of a shipped table (device profiles, the allocator's regression, the trace
model, the JPEG size table ...) takes either a file path or nothing (the shipped file);
a file that cannot be read or is not JSON gives a ConfigError naming it and the line.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError


def parse_json_text(text: str, origin: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{origin}: not valid JSON ({exc.msg}, line {exc.lineno})") from None


def read_json_file(path: str | Path, what: str) -> tuple[Any, str]:
    """(data, origin) of a user's JSON file; ``what`` names it in errors."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {path}: {exc.strerror}") from None
    return parse_json_text(text, str(path)), str(path)


def read_shipped_json(package: str, relative: str, missing: str | None = None) -> tuple[Any, str]:
    """(data, origin) of a JSON file shipped inside ``package`` at ``relative``."""
    res = resources.files(package).joinpath(*relative.split("/"))
    origin = f"{package.replace('.', '/')}/{relative}"
    if not res.is_file():
        raise ConfigError(missing or f"the package has no {origin}: reinstall a3d")
    return parse_json_text(res.read_text(), origin), origin


def load_json(
    path: str | Path | None, package: str, relative: str, what: str, missing: str | None = None
) -> tuple[Any, str]:
    """A user's file when ``path`` is given, else the shipped one."""
    if path is None:
        return read_shipped_json(package, relative, missing)
    return read_json_file(path, what)
