"""Reading a JSON object field by field, with errors a user can act on.

Every error is a :class:`a3d.errors.ConfigError` naming the file (``origin``), the field's
path (``centreline[3].radius_m``) and what was wrong with the value.
"""

from __future__ import annotations

import math
from typing import Any

from a3d.errors import ConfigError


class Fields:
    """Reads one JSON object, naming ``origin: path.key`` in every error."""

    def __init__(self, origin: str, path: str, obj: Any, known: set[str]) -> None:
        self.origin, self.path = origin, path
        if not isinstance(obj, dict):
            raise self.error(f"expected a JSON object, got {type(obj).__name__}", key=None)
        unknown = sorted(set(obj) - known)
        if unknown:
            raise self.error(
                f"unknown field {unknown[0]!r} (known: {', '.join(sorted(known))})", key=None
            )
        self.obj: dict[str, Any] = obj

    def where(self, key: str | None) -> str:
        if key is None:
            return self.path or "<top level>"
        return f"{self.path}.{key}" if self.path else key

    def error(self, msg: str, key: str | None) -> ConfigError:
        return ConfigError(f"{self.origin}: {self.where(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.obj

    def num(
        self,
        key: str,
        default: float | None = None,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
    ) -> float:
        if key not in self.obj:
            if default is None:
                raise self.error("missing (a number is required)", key)
            return default
        v = self.obj[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(f"expected a number, got {v!r}", key)
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.error(f"expected a number {'>' if lo_open else '>='} {lo:g}, got {v!r}", key)
        if hi is not None and v > hi:
            raise self.error(f"expected a number <= {hi:g}, got {v!r}", key)
        return float(v)

    def text(self, key: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        if key not in self.obj:
            if default is None:
                raise self.error("missing (a string is required)", key)
            return default
        v = self.obj[key]
        if not isinstance(v, str):
            raise self.error(f"expected a string, got {v!r}", key)
        if choices and v not in choices:
            raise self.error(f"expected one of {', '.join(choices)}; got {v!r}", key)
        return v

    def items(self, key: str, required: bool = False, most: int | None = None) -> list[Any]:
        """The list at ``key``, of at most ``most`` items (checked before any is used)."""
        if key not in self.obj:
            if required:
                raise self.error("missing (a list is required)", key)
            return []
        v = self.obj[key]
        if not isinstance(v, list):
            raise self.error(f"expected a list, got {type(v).__name__}", key)
        if most is not None and len(v) > most:
            raise self.error(f"at most {most:,} items, got {len(v):,}", key)
        return v
