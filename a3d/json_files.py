"""Reading the JSON files the stack ships or a user passes, with errors a user can act on.

Every loader of a shipped table (device profiles, the allocator's regression, the trace
model, the JPEG size table ...) takes either a file path or nothing (the shipped file);
a file that cannot be read or is not JSON gives a ConfigError naming it and the line.
"""

from __future__ import annotations

import json
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError

#: The largest JSON (or TOML) file read (a route of 50 km with thousands of obstacles
#: is < 2 MB).
MAX_JSON_BYTES = 32 << 20
#: The deepest nesting of arrays and objects (the stack's files nest < 10 deep): deeper
#: is refused before parsing, which would otherwise recurse until RecursionError.
MAX_JSON_DEPTH = 64
_BRACKETS = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]')
_TOML_BRACKETS = re.compile(r'"(?:[^"\\]|\\.)*"?|\'[^\']*\'?|#[^\n]*|[\[\]{}]')


def nesting_depth(text: str, toml: bool = False) -> int:
    """The deepest nesting of ``[`` and ``{`` in ``text`` (outside strings and, in TOML,
    comments), in one pass without recursion; malformed text gets a number too (the
    parser then says what is wrong)."""
    depth = deepest = 0
    for m in (_TOML_BRACKETS if toml else _BRACKETS).finditer(text):
        c = m.group()
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
    return deepest


def check_bounds(text: str, origin: str, *, toml: bool = False) -> None:
    """Refuse, before parsing, a text larger or deeper than a3d reads."""
    kind = "TOML" if toml else "JSON"
    if len(text) > MAX_JSON_BYTES:
        raise ConfigError(
            f"{origin}: {len(text):,} characters, more than a3d reads in {kind} "
            f"({MAX_JSON_BYTES:,})"
        )
    depth = nesting_depth(text, toml)
    if depth > MAX_JSON_DEPTH:
        raise ConfigError(
            f"{origin}: nested {depth:,} levels deep; a3d reads {kind} of at most "
            f"{MAX_JSON_DEPTH} levels"
        )


def parse_json_text(text: str, origin: str) -> Any:
    """JSON within :func:`check_bounds`, errors naming ``origin``."""
    check_bounds(text, origin)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{origin}: not valid JSON ({exc.msg}, line {exc.lineno})") from None


def read_text_bounded(path: str | Path, what: str, most: int = MAX_JSON_BYTES) -> str:
    """A user's text file of at most ``most`` bytes (its size checked before reading)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > most:
                raise ConfigError(f"{what} {path}: {size:,} bytes, more than a3d reads ({most:,})")
            data = f.read(most + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {path}: {exc.strerror}") from None
    if len(data) > most:  # a pipe or a file still growing
        raise ConfigError(f"{what} {path}: more than a3d reads ({most:,} bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {path} is not a UTF-8 text file") from None


def read_json_file(path: str | Path, what: str) -> tuple[Any, str]:
    """(data, origin) of a user's JSON file; ``what`` names it in errors."""
    return parse_json_text(read_text_bounded(path, what), str(path)), str(path)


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
