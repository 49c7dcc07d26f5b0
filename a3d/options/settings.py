"""Command-line options declared once, on the settings dataclasses, and config files.

Every ``a3d`` command declares its options this one way: a settings dataclass
(``FlightSpec``, ``OnboardConfig``, ``StudySettings`` ...) marks each field a user may set
with :func:`option`: its flag (or a positional argument), help text, type (an
:mod:`a3d.options.types` check), group and old spellings. The field's default is the
option's default, declared nowhere else. :func:`add_options` turns those fields into
argparse arguments; :func:`build` makes the dataclass from, in order, the field
defaults, ``--from-spec`` (a ``--json`` summary's ``spec``), ``--config`` (TOML or JSON)
and the command line. Every value, typed or read from a file, goes through the same
type; a key that is no option is an error naming the file. An old spelling still
parses, with a warning on stderr naming the current one.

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
from a3d.options.types import add_aliased, flag_action, input_file, warn_old_spelling

_KEY = "a3d_option"


@dataclass(frozen=True)
class Option:
    help: str
    flag: str = ""  # default: --FIELD-NAME (a positional's: FIELD_NAME)
    short: str = ""  # a one-letter spelling shown beside the flag, e.g. -q
    type: Callable[[str], Any] | None = None  # argparse type; also checks file values
    choices: Sequence[str] | None = None
    metavar: str | None = None
    group: str = ""
    aliases: tuple[str, ...] = ()  # old spellings: accepted with a warning, hidden from --help
    repeat: bool = False  # a list: the flag is given once per item
    # With repeat: ``type`` returns a list (a comma list of values) that extends the field.
    split: bool = False
    # "+": the flag (or positional) takes one or more values at once (with repeat, again
    # and again); "?": a positional that may be left out.
    nargs: str | None = None
    positional: bool = False
    negatable: bool = True  # an on/off field: --x/--no-x; False: --x alone turns it on
    exclusive: str = ""  # options with the same name here are mutually exclusive
    # Shown in --help as the default instead of the field's (a default the help explains).
    shown_default: Any = dataclasses.field(default=None, compare=False)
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
        if self.opt.positional:
            return self.opt.flag or self.field.name
        return self.opt.flag or "--" + self.field.name.replace("_", "-")

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")

    @property
    def is_flag(self) -> bool:
        return self.field.type in (bool, "bool")

    @property
    def required(self) -> bool:
        f = self.field
        return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING

    def default(self) -> Any:
        if self.opt.shown_default is not None:
            return self.opt.shown_default
        f = self.field
        if f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            return None
        return self.opt.from_field(value) if self.opt.from_field else value


_CLASSES = "_a3d_settings_classes"


def _added_key(cls: type) -> str:
    return f"_a3d_fields_{cls.__module__}.{cls.__qualname__}"


def _bound(cls: type, ns: argparse.Namespace | None = None) -> list[_Bound]:
    """The option fields of ``cls``; with ``ns``, those its command added (as
    :func:`add_options` recorded them)."""
    added: frozenset[str] | None = None
    if ns is not None:
        added = getattr(ns, _added_key(cls), None)
    return [
        _Bound(f, f.metadata[_KEY])
        for f in dataclasses.fields(cls)
        if _KEY in f.metadata and (added is None or f.name in added)
    ]


def add_options(
    parser: argparse.ArgumentParser,
    cls: type,
    groups: dict[str, Any] | None = None,
    *,
    skip: Iterable[str] = (),
    helps: dict[str, str] | None = None,
    shown_defaults: dict[str, Any] | None = None,
) -> None:
    """Add an argument for each :func:`option` field of ``cls`` but the ``skip`` ones
    (defaults are SUPPRESS in the namespace, so :func:`build` can tell what the command
    line gave; a field without a default is a required option). ``helps`` and
    ``shown_defaults`` (by field name) say it for one of several commands that share the
    settings (e.g. a study's own default policies)."""
    groups = dict(groups or {})
    helps, shown_defaults = helps or {}, shown_defaults or {}
    skipped = frozenset(skip)
    unknown = (skipped | set(helps) | set(shown_defaults)) - {
        f.name for f in dataclasses.fields(cls)
    }
    if unknown:
        raise TypeError(f"{cls.__name__} has no fields {sorted(unknown)}")
    # What this command has of cls (a class may be added in parts, around another's).
    added = {b.field.name for b in _bound(cls)} - skipped
    before: frozenset[str] = parser.get_default(_added_key(cls)) or frozenset()
    parser.set_defaults(**{_added_key(cls): before | added})
    # The command's settings classes: a config file's key may belong to any of them.
    classes = parser.get_default(_CLASSES) or ()
    if cls not in classes:
        parser.set_defaults(**{_CLASSES: (*classes, cls)})
    exclusive: dict[tuple[str, str], Any] = {}
    for b in _bound(cls):
        if b.field.name in skipped:
            continue
        name = b.field.name
        if name in helps or name in shown_defaults:
            opt = dataclasses.replace(
                b.opt,
                help=helps.get(name, b.opt.help),
                shown_default=shown_defaults.get(name, b.opt.shown_default),
            )
            b = _Bound(b.field, opt)
        g = b.opt.group
        if g and g not in groups:
            groups[g] = parser.add_argument_group(g)
        target = groups[g] if g else parser
        if b.opt.exclusive:
            key = (g, b.opt.exclusive)
            if key not in exclusive:
                exclusive[key] = target.add_mutually_exclusive_group()
            target = exclusive[key]
        kw: dict[str, Any] = {"default": argparse.SUPPRESS}
        if b.is_flag:
            kw["action"] = flag_action() if b.opt.negatable else "store_true"
        else:
            if b.opt.repeat:
                kw["action"] = "extend" if b.opt.split or b.opt.nargs else "append"
            else:
                kw["action"] = "store"
            if b.opt.nargs is not None:
                kw["nargs"] = b.opt.nargs
            if b.opt.type is not None:
                kw["type"] = b.opt.type
            if b.opt.choices is not None:
                kw["choices"] = b.opt.choices
            if b.opt.metavar is not None:
                kw["metavar"] = b.opt.metavar
        if b.opt.positional:
            if not b.required and b.opt.nargs is None:
                kw["nargs"] = "?"
                if "type" in kw:  # argparse runs a left-out '?' positional's default
                    kw["type"] = _passing_suppress(kw["type"])  # through its type
            action: Any = target.add_argument(b.dest, help=b.opt.help, **kw)
        else:
            if b.required:
                kw["required"] = True
            flags = (b.opt.short, b.flag) if b.opt.short else (b.flag,)
            action = add_aliased(target, flags, b.opt.aliases, dest=b.dest, help=b.opt.help, **kw)
        action.shown_default = b.default()
        action.a3d_field = f"{cls.__name__}.{b.field.name}"


def _passing_suppress(kind: Callable[[str], Any]) -> Callable[[str], Any]:
    """``kind``, but SUPPRESS (the default of a left-out optional positional, which
    argparse converts as if given; Python 3.11) comes back as it is, so nothing is set."""

    def parse(text: str) -> Any:
        return text if text is argparse.SUPPRESS else kind(text)

    parse.__name__ = getattr(kind, "__name__", "value")
    return parse


def add_config_options(
    parser: argparse.ArgumentParser, spec: bool = False, example: str = "tau_s = 5.0"
) -> None:
    """``--config`` (and with ``spec`` ``--from-spec``); ``example``: one of its keys."""
    g = parser.add_argument_group("config files (the command line overrides them)")
    g.add_argument(
        "--config",
        type=input_file("config file", text=True),
        metavar="FILE",
        help="settings from a TOML (or JSON) file whose keys are this command's long "
        f"options with _ for - (e.g. {example})",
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


def _by_key(cls: type, ns: argparse.Namespace | None = None) -> dict[str, _Bound]:
    keys: dict[str, _Bound] = {}
    for b in _bound(cls, ns):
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
    if b.opt.repeat or b.opt.nargs == "+":
        items = value if isinstance(value, list) else [value]
        out = [one(v) for v in items]
        if b.opt.split:
            out = [v for vs in out for v in vs]
    else:
        out = one(value)
    if b.opt.choices is not None:
        for v in out if isinstance(out, list) else [out]:
            if v not in b.opt.choices:
                raise ConfigError(f"{where}: {v!r} is not one of {', '.join(b.opt.choices)}")
    return out


def config_values(
    cls: type, data: dict[str, Any], source: str, ns: argparse.Namespace | None = None
) -> dict[str, Any]:
    """Option values (by dest) from a config file's table (with ``ns``: only the
    options its command has)."""
    keys = _by_key(cls, ns)
    others = {
        k for other in getattr(ns, _CLASSES, ()) if other is not cls for k in _by_key(other, ns)
    }
    out: dict[str, Any] = {}
    for key, value in data.items():
        b = keys.get(key)
        if b is None and key in others:
            continue  # another of the command's settings classes takes it
        if b is None:
            near = difflib.get_close_matches(key, [*keys, *others], n=1)
            hint = f"; did you mean {near[0]}?" if near else ""
            raise ConfigError(f"{source}: unknown setting {key!r}{hint}")
        if b.dest in out:
            raise ConfigError(f"{source}: {key!r} repeats a setting given under another name")
        if key != b.dest:
            current = b.dest if b.opt.positional else b.flag.lstrip("-").replace("-", "_")
            warn_old_spelling(f"{source}: {key}", current)
        out[b.dest] = _convert(b, value, f"{source}: {key}")
    return out


def spec_values(
    cls: type, path: Path, drop: Iterable[str] = (), ns: argparse.Namespace | None = None
) -> dict[str, Any]:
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
    for b in _bound(cls, ns):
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
        values.update(spec_values(cls, spec, drop=("log", "log_path", "overwrite"), ns=ns))
    config = getattr(ns, "config", None)
    if config is not None:
        values.update(config_values(cls, read_config(config), str(config), ns))
    bound = _bound(cls, ns)
    for b in bound:
        if hasattr(ns, b.dest):
            values[b.dest] = getattr(ns, b.dest)
    kwargs: dict[str, Any] = {}
    for b in bound:
        if b.dest in values:
            v = values[b.dest]
            kwargs[b.field.name] = b.opt.to_field(v) if b.opt.to_field else v
    for name, make in (derived or {}).items():
        if name not in kwargs:
            kwargs[name] = make(kwargs)
    return cls(**kwargs)


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls``: for an option of one command
    whose default is another's setting (declared there once)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            raise TypeError(f"{cls.__name__}.{name} has no default")
    raise TypeError(f"{cls.__name__} has no field {name!r}")


def check_fields(obj: Any) -> None:
    """For ``__post_init__``: the numbers and choices of ``obj`` set in code obey the same
    rules (the options' types) as those given on the command line."""
    for b in _bound(type(obj)):
        value = getattr(obj, b.field.name)
        if b.opt.from_field is not None:
            value = b.opt.from_field(value)
        if value is None or b.is_flag or b.opt.repeat or b.opt.nargs == "+":
            continue
        require = getattr(b.opt.type, "require", None)
        if require is not None:
            require(value, b.flag)
        if b.opt.choices is not None and value not in b.opt.choices:
            raise ConfigError(f"{b.flag} {value!r}: use one of {', '.join(b.opt.choices)}")
