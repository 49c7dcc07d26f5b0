"""Every ``--help`` page speaks one vocabulary: each option has help text, a duration
option's name carries its unit, a default is stated once, as ``(default: X)``."""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator

import pytest

from a3d.cli import build_parser, main

DURATION_WORDS = re.compile(
    r"timeout|interval|delay|duration|time-limit|tau|warmup|deadline|latency|period|"
    r"episode\b|rtt|per-point|endurance|-time\b"
)
UNIT_SUFFIX = re.compile(r"-(s|ms|ns)$")


def _parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    def walk(p: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.ArgumentParser]]:
        yield p.prog, p
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sp in dict.fromkeys(a.choices.values()):
                    yield from walk(sp)

    yield from walk(build_parser())


PARSERS = dict(_parsers())


def _options(p: argparse.ArgumentParser) -> Iterator[argparse.Action]:
    for a in p._actions:
        if isinstance(a, argparse._HelpAction | argparse._VersionAction):
            continue
        if isinstance(a, argparse._SubParsersAction) or a.help == argparse.SUPPRESS:
            continue
        yield a


def _shown_flags(a: argparse.Action) -> list[str]:
    hidden = getattr(a, "hidden_aliases", ())
    return [s for s in a.option_strings if s not in hidden]


def test_the_walk_finds_every_command() -> None:
    progs = set(PARSERS)
    for cmd in (
        "a3d hil run",
        "a3d hil fault",
        "a3d model info",
        "a3d model flight-check",
        "a3d scheduler traces synth",
        "a3d edge serve",
        "a3d params apply",
    ):
        assert cmd in progs
    assert len(progs) >= 25


@pytest.mark.parametrize("prog", sorted(PARSERS))
def test_help_page(prog: str) -> None:
    p = PARSERS[prog]
    p.format_help()  # renders (a bad %-format in a help text raises here)
    formatter = p._get_formatter()
    for a in _options(p):
        name = "/".join(_shown_flags(a)) or a.dest
        assert a.help and a.help.strip(), f"{prog} {name}: no help text"
        text = formatter._expand_help(a)  # the help as printed, its default appended
        stated = re.findall(r"[(;,] ?default\b[^)]*", text, re.IGNORECASE)
        assert len(stated) <= 1, f"{prog} {name}: the default is stated twice: {text!r}"
        for d in stated:
            assert d.startswith("(default: "), f"{prog} {name}: not the (default: X) style: {d!r}"
        assert "%(default)" not in (a.help or ""), f"{prog} {name}: writes its own default"
        flags = _shown_flags(a)
        longs = [f for f in flags if f.startswith("--")]
        is_duration = getattr(a.type, "is_duration", False)
        if longs and (is_duration or DURATION_WORDS.search(longs[0])):
            assert UNIT_SUFFIX.search(longs[0]), f"{prog} {longs[0]}: a duration without unit"


def test_old_spellings_still_parse_but_are_hidden() -> None:
    ns = build_parser().parse_args(["edge", "serve", "--insecure", "--idle-timeout", "7"])
    assert ns.idle_timeout_s == 7.0
    page = PARSERS["a3d edge serve"].format_help()
    assert "--idle-timeout-s" in page and "--idle-timeout " not in page
    assert "--device-profile" not in page and "--edge-profile" in page
    run = build_parser().parse_args(["hil", "run", "--device-profile", "jetson_nano"])
    assert run.onboard_profile == "jetson_nano"


# Options of every command: --config/--from-spec read the fields' values from a file.
FILE_OPTIONS = {"--config", "--from-spec"}


@pytest.mark.parametrize("prog", sorted(p for p in PARSERS if p != "a3d"))
def test_every_option_is_a_settings_field(prog: str) -> None:
    """One way to declare an option: a field of a settings dataclass (a3d.options)."""
    for a in _options(PARSERS[prog]):
        if set(a.option_strings) & FILE_OPTIONS:
            continue
        name = "/".join(_shown_flags(a)) or a.dest
        assert getattr(a, "a3d_field", None), f"{prog} {name}: not declared by option()"


def test_an_old_spelling_warns_and_names_the_new_one(capsys: pytest.CaptureFixture[str]) -> None:
    ns = build_parser().parse_args(["study", "vmax", "--policies", "a3d,local", "--engine", "ray"])
    assert (ns.policy, ns.executor) == (["a3d", "local"], "ray")
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "a3d: warning: --policies is deprecated; use --policy",
        "a3d: warning: --engine is deprecated; use --executor",
    ]
    build_parser().parse_args(["study", "vmax", "--policy", "a3d"])
    assert capsys.readouterr().err == ""


def test_top_level_help_exits_zero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    assert "hil" in capsys.readouterr().out
