"""The argparse side of every ``a3d`` command: its parser class, its help format, and the
types that check each value where it enters.

One rule per kind of value, used by every command: a port is 1-65535, a duration is
finite and positive and its option name ends in ``-s`` (or ``-ms``), a file to read
exists and (for text) decodes as UTF-8, a file to write has an existing folder, a
ZeroMQ endpoint is ``tcp://HOST:PORT``, ``ipc://PATH`` or ``inproc://NAME``. A type
raises :class:`argparse.ArgumentTypeError`; the parser prints it as one line and exits 2
before anything starts. Config files (:mod:`a3d.options.settings`) run their values through
the same types.
"""

from __future__ import annotations

import argparse
import codecs
import enum
import math
import os
import re
import stat
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from a3d.errors import ConfigError

#: The most cores an option may name (the allocator's lambda, a profile's range): far
#: above any edge machine, far below a typo such as 1e12.
MAX_CORES = 1024.0
#: How much of a text file is decoded to tell text from binary before the run starts.
TEXT_SNIFF_BYTES = 1 << 20

DURATION_UNITS = ("s", "ms")


class HelpFormatter(argparse.HelpFormatter):
    """One defaults style: ``(default: X)`` once, after the help text, unless the help
    already says what the default is. Descriptions keep their paragraphs; indented
    lines (examples) are kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if text == argparse.SUPPRESS or "(default" in text.lower():
            return text
        default = getattr(action, "shown_default", action.default)
        if isinstance(action, _Flag):
            return f"{text} (default: on)" if default is True else text
        shown = format_default(default)
        if shown is None or isinstance(action, argparse._StoreConstAction | argparse._CountAction):
            return text
        return f"{text} (default: {shown.replace('%', '%%')})"

    def _format_action_invocation(self, action: argparse.Action) -> str:
        hidden = getattr(action, "hidden_aliases", ())
        if not hidden:
            return super()._format_action_invocation(action)
        shown = [s for s in action.option_strings if s not in hidden]
        saved, action.option_strings = action.option_strings, shown
        try:
            return super()._format_action_invocation(action)
        finally:
            action.option_strings = saved

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out: list[str] = []
        for para in re.split(r"\n\s*\n", text.strip("\n")):
            lines = para.splitlines()
            if any(line[:1].isspace() for line in lines[1:]) or para[:1].isspace():
                out.append("\n".join(indent + line for line in lines))
            else:
                out.append(super()._fill_text(" ".join(lines), width, indent))
        return "\n\n".join(out)


def format_default(value: Any) -> str | None:
    """How a default is shown in help; None: not shown (no value, or off)."""
    if value is None or value is argparse.SUPPRESS or value is False:
        return None
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, list | tuple | frozenset | set):
        return ", ".join(str(format_default(v)) for v in value) if value else None
    if isinstance(value, float) and math.isinf(value):
        return "no limit"
    return str(value)


class _Flag(argparse.BooleanOptionalAction):
    """``--x/--no-x`` without argparse's own (second) default note."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        help_text = kwargs.pop("help", None)
        super().__init__(*args, **kwargs)
        self.help = help_text


class A3DArgumentParser(argparse.ArgumentParser):
    """Every ``a3d`` parser: the help format above, and a usage error as one line."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")


def warn_old_spelling(used: str, current: str) -> None:
    """One line on stderr: ``used`` is an old spelling (still accepted) of ``current``."""
    print(f"a3d: warning: {used} is deprecated; use {current}", file=sys.stderr)


def add_aliased(
    target: Any, flag: str | Sequence[str], aliases: Sequence[str], **kwargs: Any
) -> argparse.Action:
    """``target.add_argument(flag, ...)`` that also takes the old spellings ``aliases``,
    accepted for one release with a warning, and left out of ``--help``. ``flag``: the
    shown spellings (e.g. ``("-q", "--quiet")``)."""
    flags = (flag,) if isinstance(flag, str) else tuple(flag)
    if aliases:
        kind = kwargs.get("action")
        base: type[argparse.Action] = target._registry_get("action", kind, kind)
        current = next((f for f in flags if f.startswith("--")), flags[0])
        kwargs["action"] = _warning_on(base, set(aliases), current)
    action: argparse.Action = target.add_argument(*flags, *aliases, **kwargs)
    hidden = set(aliases) | {"--no-" + a[2:] for a in aliases if a.startswith("--")}
    action.hidden_aliases = hidden  # type: ignore[attr-defined]
    return action


def _warning_on(base: type[argparse.Action], old: set[str], flag: str) -> type[argparse.Action]:
    """``base`` that warns when it is given by one of the ``old`` spellings."""
    old_off = {"--no-" + a[2:] for a in old if a.startswith("--")}

    def call(
        self: argparse.Action,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        if option_string in old:
            warn_old_spelling(option_string, flag)
        elif option_string in old_off:
            warn_old_spelling(option_string, "--no-" + flag[2:])
        base.__call__(self, parser, namespace, values, option_string)

    return type(f"Old{base.__name__}", (base,), {"__call__": call})


def flag_action() -> type[argparse.Action]:
    """The action of an on/off option that a config file may set (``--x/--no-x``)."""
    return _Flag


# ---- numbers ------------------------------------------------------------------------


class Number:
    """A finite number within bounds. ``unit`` is shown in errors; a duration's unit
    (``s``, ``ms``) is what the help test checks option names against."""

    def __init__(
        self,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        integer: bool = False,
        unit: str = "",
        allow_inf: bool = False,
    ) -> None:
        self.lo, self.hi, self.lo_open = lo, hi, lo_open
        self.integer, self.unit, self.allow_inf = integer, unit, allow_inf
        self.__name__ = "integer" if integer else "number"

    @property
    def is_duration(self) -> bool:
        return self.unit in DURATION_UNITS

    def _range(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        if self.lo is not None and self.hi is not None:
            left = "(" if self.lo_open else "["
            return f"within {left}{self.lo:g}, {self.hi:g}]{u}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}{u}"
        if self.hi is not None:
            return f"<= {self.hi:g}{u}"
        return "finite"

    def __call__(self, text: str) -> float | int:
        t = text.strip()
        try:
            value: float | int = int(t) if self.integer else float(t)
        except ValueError:
            kind = "an integer" if self.integer else "a number"
            raise argparse.ArgumentTypeError(
                f"expected {kind} {self._range()}, got {text!r}"
            ) from None
        return self.check(value)

    def check(self, value: object) -> float | int:
        """``value`` (from a config file or the parser) if it is within bounds."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise argparse.ArgumentTypeError(f"expected a number {self._range()}, got {value!r}")
        if self.integer and not float(value).is_integer():
            raise argparse.ArgumentTypeError(f"expected an integer {self._range()}, got {value}")
        v: float | int = int(value) if self.integer else float(value)
        if math.isnan(v) or (math.isinf(v) and not self.allow_inf):
            bounds = self._range()
            also = "" if bounds == "finite" else f" and {bounds}"  # inf may be > 0: say why
            raise argparse.ArgumentTypeError(f"must be a finite number{also}, got {value}")
        low_bad = self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo)
        high_bad = self.hi is not None and v > self.hi
        if low_bad or high_bad:
            raise argparse.ArgumentTypeError(f"must be {self._range()}, got {value:g}")
        return v

    def require(self, value: object, name: str) -> float | int:
        """:meth:`check` for values set in code: a ConfigError naming ``name``."""
        try:
            return self.check(value)
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"{name}: {exc}") from None


def seconds(lo: float = 0.0, *, hi: float | None = None, zero_ok: bool = False) -> Number:
    """A duration in seconds: finite, > 0 (or >= 0 with ``zero_ok``)."""
    return Number(lo=lo, hi=hi, lo_open=not zero_ok, unit="s")


POSITIVE_S = seconds()
NON_NEGATIVE_S = seconds(zero_ok=True)
NON_NEGATIVE_MS = Number(lo=0.0, unit="ms")
POSITIVE = Number(lo=0.0, lo_open=True)
NON_NEGATIVE = Number(lo=0.0)
FINITE = Number()
FRACTION = Number(lo=0.0, hi=1.0)
CORES = Number(lo=0.0, lo_open=True, hi=MAX_CORES, unit="cores")
COUNT = Number(lo=1, integer=True)
COUNT_OR_ZERO = Number(lo=0, integer=True)
SEED = Number(lo=0, hi=2**32 - 1, integer=True)
PORT = Number(lo=1, hi=65535, integer=True)
PORT_OR_ZERO = Number(lo=0, hi=65535, integer=True)
HERTZ = Number(lo=0.0, lo_open=True, unit="Hz")
MBIT_S = Number(lo=0.0, lo_open=True, unit="Mbit/s")


def count(lo: int = 1, hi: int | None = None) -> Number:
    return Number(lo=lo, hi=hi, integer=True)


# ---- paths --------------------------------------------------------------------------


def _readable(path: Path, what: str) -> None:
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{what} {path} does not exist")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"{what} {path} is not readable")


def _check_text(path: Path, what: str) -> None:
    decoder = codecs.getincrementaldecoder("utf-8")()
    try:
        with path.open("rb") as f:
            chunk = f.read(TEXT_SNIFF_BYTES)
            decoder.decode(chunk, final=len(chunk) < TEXT_SNIFF_BYTES)
    except UnicodeDecodeError:
        raise argparse.ArgumentTypeError(f"{what} {path} is not a UTF-8 text file") from None
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot read {what} {path}: {exc.strerror}") from None
    if b"\0" in chunk:
        raise argparse.ArgumentTypeError(f"{what} {path} is a binary file, not text")


def input_file(what: str = "file", *, text: bool = False) -> Callable[[str], Path]:
    """An existing, readable file (with ``text``: UTF-8 text, no NUL bytes)."""

    def parse(value: str) -> Path:
        path = Path(value).expanduser()
        _readable(path, what)
        if not path.is_file():
            raise argparse.ArgumentTypeError(f"{what} {path} is not a file")
        if text:
            _check_text(path, what)
        return path

    parse.__name__ = what
    return parse


def secret_file(what: str) -> Callable[[str], Path]:
    """A secret key: a readable text file, or a pipe (``/dev/fd/N``) that is not read
    here, since its one reader is the key loader."""
    check = input_file(what, text=True)

    def parse(value: str) -> Path:
        path = Path(value).expanduser()
        _readable(path, what)
        if stat.S_ISFIFO(path.stat().st_mode):
            return path
        return check(value)

    parse.__name__ = what
    return parse


def name_or_text_file(what: str) -> Callable[[str], str]:
    """A shipped name or a file path. When ``value`` names an existing file it must be
    readable UTF-8 text; anything else is left to the loader, which knows the names."""

    check = input_file(what, text=True)

    def parse(value: str) -> str:
        if not value.strip():
            raise argparse.ArgumentTypeError(f"expected a {what} name or file, got ''")
        if Path(value).expanduser().exists():
            check(value)
        return value

    parse.__name__ = what
    return parse


def input_dir(what: str = "folder") -> Callable[[str], Path]:
    def parse(value: str) -> Path:
        path = Path(value).expanduser()
        _readable(path, what)
        if not path.is_dir():
            raise argparse.ArgumentTypeError(f"{what} {path} is not a folder")
        return path

    parse.__name__ = what
    return parse


def output_file(what: str = "output file") -> Callable[[str], Path]:
    """A file to write: its folder exists and is writable, and it is not a folder."""

    def parse(value: str) -> Path:
        path = Path(value).expanduser()
        if not value.strip() or path.is_dir():
            raise argparse.ArgumentTypeError(f"{what} {value!r} is a folder, not a file")
        parent = path.parent
        if not parent.is_dir():
            raise argparse.ArgumentTypeError(f"folder {parent} of {what} {path} does not exist")
        if not os.access(parent, os.W_OK):
            raise argparse.ArgumentTypeError(f"folder {parent} of {what} {path} is not writable")
        return path

    parse.__name__ = what
    return parse


def output_path(what: str = "output", *, folder: bool = False) -> Callable[[str], Path]:
    """A file (or with ``folder`` a folder) the command creates with its missing parents:
    nothing on the way is a file, the path itself is not the other kind, and the deepest
    existing folder is writable."""

    def parse(value: str) -> Path:
        if not value.strip():
            raise argparse.ArgumentTypeError(f"expected a path for the {what}, got ''")
        path = Path(value).expanduser()
        if path.exists() and path.is_dir() != folder:
            kind = "a folder" if path.is_dir() else "a file"
            raise argparse.ArgumentTypeError(f"{what} {path} is {kind}")
        probe = path.parent
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        if not probe.is_dir():
            raise argparse.ArgumentTypeError(f"{what} {path}: {probe} is a file, not a folder")
        if not os.access(probe, os.W_OK):
            raise argparse.ArgumentTypeError(f"{what} {path}: {probe} is not writable")
        return path

    parse.__name__ = what
    return parse


# ---- endpoints ----------------------------------------------------------------------

_TCP_RE = re.compile(r"tcp://(?P<host>\[[0-9A-Fa-f:.]+\]|[^:/\s\[\]]+):(?P<port>[^:/\s]+)")


def zmq_endpoint(*, bind: bool) -> Callable[[str], str]:
    """A ZeroMQ endpoint: ``tcp://HOST:PORT`` (PORT 1-65535; ``*`` for any free port when
    binding), ``ipc://PATH`` or ``inproc://NAME``."""

    def parse(value: str) -> str:
        v = value.strip()
        if v.startswith(("ipc://", "inproc://")) and len(v.split("://", 1)[1]) > 0:
            return v
        m = _TCP_RE.fullmatch(v)
        if m is None:
            example = "tcp://0.0.0.0:5570" if bind else "tcp://edge:5570"
            raise argparse.ArgumentTypeError(
                f"expected tcp://HOST:PORT (e.g. {example}), ipc://PATH or inproc://NAME, "
                f"got {value!r}"
            )
        port = m.group("port")
        if port == "*" and bind:
            return v
        try:
            PORT(port)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"port {port!r} of {value!r} must be 1-65535" + (" or * (any)" if bind else "")
            ) from None
        return v

    parse.__name__ = "endpoint"
    return parse


BIND_ENDPOINT = zmq_endpoint(bind=True)
CONNECT_ENDPOINT = zmq_endpoint(bind=False)

_MAVSDK_RE = re.compile(
    r"(?P<scheme>udpin|udpout|udp|tcpin|tcpout|tcp)://(?P<host>[^:/\s]*):(?P<port>\d+)"
    r"|serial://(?P<device>/[^:\s]+)(:(?P<baud>\d+))?"
)


def mavsdk_url(value: str) -> str:
    """A MAVSDK connection URL: ``udpin://HOST:PORT`` (udpout, tcpin, tcpout ...) or
    ``serial:///dev/DEVICE[:BAUD]``."""
    m = _MAVSDK_RE.fullmatch(value.strip())
    if m is None:
        raise argparse.ArgumentTypeError(
            "expected a MAVSDK URL such as udpin://0.0.0.0:14540 or "
            f"serial:///dev/ttyACM0:921600, got {value!r}"
        )
    if m.group("port") is not None:
        try:
            PORT(m.group("port"))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"port of {value!r} must be 1-65535") from None
    return value.strip()


mavsdk_url.__name__ = "URL"


def host_port(value: str) -> tuple[str, int]:
    """``HOST:PORT`` (PORT 0-65535, 0 = any free port); a bare ``:PORT`` is loopback."""
    host, sep, port = value.rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {value!r}")
    try:
        number = int(PORT_OR_ZERO(port))
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"port of {value!r} must be 0-65535") from None
    return host or "127.0.0.1", number


_LABEL = r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
_HOST_NAME = re.compile(rf"(?=.{{1,253}}$){_LABEL}(\.{_LABEL})*\.?")


def bind_address(value: str) -> str:
    """An address to listen on: an IPv4 or IPv6 address or a host name (so a typo is
    refused as one, not reported later as a port that is taken)."""
    import ipaddress

    text = value.strip()
    try:
        return str(ipaddress.ip_address(text.strip("[]")))
    except ValueError:
        pass
    if _HOST_NAME.fullmatch(text) is None:
        raise argparse.ArgumentTypeError(
            f"expected an IP address (127.0.0.1, 0.0.0.0, ::1) or a host name, got {value!r}"
        )
    return text


bind_address.__name__ = "address"


def is_loopback_address(host: str) -> bool:
    """Whether listening on ``host`` is reachable from this machine only."""
    import ipaddress

    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return host.rstrip(".").lower() == "localhost"


def key_value(value: str) -> tuple[str, str]:
    k, sep, v = value.partition("=")
    if not sep or not k.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {value!r}")
    return k.strip(), v


def non_empty(what: str) -> Callable[[str], str]:
    def parse(value: str) -> str:
        if not value.strip():
            raise argparse.ArgumentTypeError(f"expected a {what}, got ''")
        return value

    parse.__name__ = what
    return parse


def parsed_by(parse: Callable[[str], Any], what: str) -> Callable[[str], str]:
    """A text that ``parse`` (a core's own parser) accepts, kept as text: the core's
    error (A3DError or ValueError) becomes the usage error."""
    from a3d.errors import A3DError

    def check(value: str) -> str:
        try:
            parse(value)
        except (A3DError, ValueError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return value

    check.__name__ = what
    return check
