"""Command-line options declared once, on the settings dataclasses, and config files.

A settings dataclass (``FlightSpec``, ``OnboardConfig``, ``EdgeServerConfig``) marks each
field a user may set with :func:`option`: its flag, help text, type (an
:mod:`a3d.options.types` check), group and old spellings. :func:`add_options` turns those
fields into argparse options; :func:`build` makes the dataclass from, in order, the
field defaults, ``--from-spec`` (a ``--json`` summary's ``spec``), ``--config`` (TOML or
JSON) and the command line. Every value, typed or read from a file, goes through the
same type; a key that is no option is an error naming the file.

A config file's keys are the options' long names with ``_`` for ``-`` (``tau_s`` for
``--tau-s``, ``trace = ["a", "b"]`` for ``--trace a --trace b``); the old spellings are
accepted too, as on the command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from a3d.json_files import check_bounds, parse_json_text, read_text_bounded
from a3d.options.types import add_aliased, flag_action, input_file

_KEY = "a3d_option"


@dataclass(frozen=True)
class Option:
    help: str
    flag: str = ""  # default: --FIELD-NAME
    type: Callable[[str], Any] | None = None  # argparse type; also checks file values
    choices: Sequence[str] | None = None
    metavar: str | None = None
    group: str = ""
    aliases: tuple[str, ...] = ()  # old spellings: accepted, hidden from --help
    repeat: bool = False  # a list: the flag is given once per item
    # The field's value from the parsed one (e.g. tuple(...), an enum), and back to what
    # the option takes (for the default shown in --help and for a summary's spec).
    to_field: Callable[[Any], Any] | None = None
    from_field: Callable[[Any], Any] | None = None


def option(help: str, **kw: Any) -> dict[str, Any]:
    """``field(metadata=option(...))``: this field is a command-line option."""
    return {_KEY: Option(help, **kw)}


@dataclass(frozen=True)
class _Bound:
    field: dataclasses.Field[Any]
    opt: Option

    @property
    def flag(self) -> str:
        return self.opt.flag or "--" + self.field.name.replace("_", "-")

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")

    @property
    def is_flag(self) -> bool:
        return self.field.type in (bool, "bool")

    def default(self) -> Any:
        f = self.field
        if f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            return None
        return self.opt.from_field(value) if self.opt.from_field else value


def _bound(cls: type) -> list[_Bound]:
    return [_Bound(f, f.metadata[_KEY]) for f in dataclasses.fields(cls) if _KEY in f.metadata]


def add_options(
    parser: argparse.ArgumentParser,
    cls: type,
    groups: dict[str, Any] | None = None,
    *,
    skip: Iterable[str] = (),
) -> None:
    """Add an option for each :func:`option` field of ``cls`` (defaults are SUPPRESS in
    the namespace, so :func:`build` can tell what the command line gave)."""
    groups = dict(groups or {})
    skipped = set(skip)
    for b in _bound(cls):
        if b.field.name in skipped:
            continue
        g = b.opt.group
        if g and g not in groups:
            groups[g] = parser.add_argument_group(g)
        target = groups[g] if g else parser
        kw: dict[str, Any] = {"dest": b.dest, "default": argparse.SUPPRESS}
        if b.is_flag:
            kw["action"] = flag_action()
        else:
            kw["action"] = "append" if b.opt.repeat else "store"
            if b.opt.type is not None:
                kw["type"] = b.opt.type
            if b.opt.choices is not None:
                kw["choices"] = b.opt.choices
            if b.opt.metavar is not None:
                kw["metavar"] = b.opt.metavar
        action = add_aliased(target, b.flag, b.opt.aliases, help=b.opt.help, **kw)
        action.shown_default = b.default()  # type: ignore[attr-defined]


def add_config_options(parser: argparse.ArgumentParser, spec: bool = False) -> None:
    g = parser.add_argument_group("config files (the command line overrides them)")
    g.add_argument(
        "--config",
        type=input_file("config file", text=True),
        metavar="FILE",
        help="settings from a TOML (or JSON) file whose keys are this command's long "
        "options with _ for - (e.g. tau_s = 5.0)",
    )
    if spec:
        g.add_argument(
            "--from-spec",
            type=input_file("summary", text=True),
            metavar="SUMMARY.json",
            help="repeat a flight: the settings in the spec object of a --json summary "
            "(its log path excepted); --config and the command line override them",
        )


def read_config(path: Path) -> dict[str, Any]:
    """A config file's table: TOML, or JSON by its ``.json`` suffix."""
    text = read_text_bounded(path, "config file")
    if path.suffix.lower() == ".json":
        data = parse_json_text(text, str(path))
    else:
        check_bounds(text, str(path), toml=True)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table of settings at the top level")
    return data


def _by_key(cls: type) -> dict[str, _Bound]:
    keys: dict[str, _Bound] = {}
    for b in _bound(cls):
        keys[b.dest] = b
        for alias in b.opt.aliases:
            keys[alias.lstrip("-").replace("-", "_")] = b
    return keys


def _convert(b: _Bound, value: Any, where: str) -> Any:
    """A file's value as the parser would give it, checked by the option's type."""

    def one(v: Any) -> Any:
        if b.opt.type is None:
            if not isinstance(v, str):
                raise ConfigError(f"{where}: expected text, got {v!r}")
            return v
        check = getattr(b.opt.type, "check", None)
        try:
            if check is not None and not isinstance(v, str):
                return check(v)
            if isinstance(v, dict | list | bool):
                raise argparse.ArgumentTypeError(f"expected a single value, got {v!r}")
            return b.opt.type(str(v))
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    if b.is_flag:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if b.opt.repeat:
        items = value if isinstance(value, list) else [value]
        out = [one(v) for v in items]
    else:
        out = one(value)
    if b.opt.choices is not None:
        for v in out if b.opt.repeat else [out]:
            if v not in b.opt.choices:
                raise ConfigError(f"{where}: {v!r} is not one of {', '.join(b.opt.choices)}")
    return out


def config_values(cls: type, data: dict[str, Any], source: str) -> dict[str, Any]:
    """Option values (by dest) from a config file's table."""
    keys = _by_key(cls)
    out: dict[str, Any] = {}
    for key, value in data.items():
        b = keys.get(key)
        if b is None:
            near = difflib.get_close_matches(key, list(keys), n=1)
            hint = f"; did you mean {near[0]}?" if near else ""
            raise ConfigError(f"{source}: unknown setting {key!r}{hint}")
        if b.dest in out:
            raise ConfigError(f"{source}: {key!r} repeats a setting given under another name")
        out[b.dest] = _convert(b, value, f"{source}: {key}")
    return out


def spec_values(cls: type, path: Path, drop: Iterable[str] = ()) -> dict[str, Any]:
    """Option values from the ``spec`` of a ``--json`` summary (keyed by field name;
    result keys that are no option are left out, and so are the ``drop`` fields)."""
    data = parse_json_text(read_text_bounded(path, "summary"), str(path))
    spec = data.get("spec", data) if isinstance(data, dict) else None
    if not isinstance(spec, dict) or not spec:
        raise ConfigError(f"{path}: no spec object (give the output of a --json run)")
    # As strict as a config file: every key is a field (or a result the run added to
    # the spec), so a misspelt setting is an error, not a flight with the default.
    known = {f.name for f in dataclasses.fields(cls)} | set(getattr(cls, "SPEC_RESULT_KEYS", ()))
    where = "spec." if "spec" in data else ""
    for key in spec:
        if key not in known:
            near = difflib.get_close_matches(str(key), sorted(known), n=1)
            hint = f"; did you mean {near[0]}?" if near else ""
            what = "setting" if where else "setting (no spec object: is this a --json summary?)"
            raise ConfigError(f"{path}: unknown {what} {where}{key}{hint}")
    dropped = set(drop)
    out: dict[str, Any] = {}
    for b in _bound(cls):
        name = b.field.name
        if name in dropped or name not in spec or spec[name] is None:
            continue
        value = b.opt.from_field(spec[name]) if b.opt.from_field else spec[name]
        out[b.dest] = _convert(b, value, f"{path}: spec.{name}")
    return out


def build(
    cls: type,
    ns: argparse.Namespace,
    derived: dict[str, Callable[[dict[str, Any]], Any]] | None = None,
) -> Any:
    """``cls`` from its defaults, ``--from-spec``, ``--config``, then the command line.
    ``derived``: field -> its value from the others' when no layer set it (a default
    that depends on other settings, e.g. a log named by the drone id)."""
    values: dict[str, Any] = {}
    spec = getattr(ns, "from_spec", None)
    if spec is not None:
        # where the repeated flight's log goes is this run's to say
        values.update(spec_values(cls, spec, drop=("log", "log_path", "overwrite")))
    config = getattr(ns, "config", None)
    if config is not None:
        values.update(config_values(cls, read_config(config), str(config)))
    for b in _bound(cls):
        if hasattr(ns, b.dest):
            values[b.dest] = getattr(ns, b.dest)
    kwargs: dict[str, Any] = {}
    for b in _bound(cls):
        if b.dest in values:
            v = values[b.dest]
            kwargs[b.field.name] = b.opt.to_field(v) if b.opt.to_field else v
    for name, make in (derived or {}).items():
        if name not in kwargs:
            kwargs[name] = make(kwargs)
    return cls(**kwargs)


def check_fields(obj: Any) -> None:
    """For ``__post_init__``: the numbers and choices of ``obj`` set in code obey the same
    rules (the options' types) as those given on the command line."""
    for b in _bound(type(obj)):
        value = getattr(obj, b.field.name)
        if b.opt.from_field is not None:
            value = b.opt.from_field(value)
        if value is None or b.is_flag or b.opt.repeat:
            continue
        require = getattr(b.opt.type, "require", None)
        if require is not None:
            require(value, b.flag)
        if b.opt.choices is not None and value not in b.opt.choices:
            raise ConfigError(f"{b.flag} {value!r}: use one of {', '.join(b.opt.choices)}")
