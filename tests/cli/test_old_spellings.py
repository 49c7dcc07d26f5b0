"""Every old spelling of every ``a3d`` option (what a user's scripts may still say) is
still taken, for the option it used to name, with one warning that names the current
spelling; ``--help`` shows the current spelling only."""

from __future__ import annotations

import argparse
import re

import pytest

from tests.cli.test_help import PARSERS, _shown_flags

# (command, old spelling, current spelling): each that a release shipped.
OLD_SPELLINGS = sorted(
    (prog, old, next(f for f in [*_shown_flags(a), a.option_strings[0]] if f.startswith("--")))
    for prog, p in PARSERS.items()
    for a in p._actions
    for old in getattr(a, "hidden_aliases", ())
    if old in a.option_strings  # (the --no- form of an alias exists for an on/off option)
)


def test_the_old_spellings_are_found() -> None:
    olds = {old for _, old, _ in OLD_SPELLINGS}
    # a few that the README names, so an empty list cannot pass
    assert {"--device-profile", "--time-limit", "--tau", "--policies", "--engine"} <= olds


@pytest.mark.parametrize(("prog", "old", "current"), OLD_SPELLINGS)
def test_an_old_spelling_sets_its_option_and_warns(
    prog: str, old: str, current: str, capsys: pytest.CaptureFixture[str]
) -> None:
    p = PARSERS[prog]
    action = p._option_string_actions[old]
    assert p._option_string_actions[current] is action, f"{prog} {old}: another option"
    assert old not in _shown_flags(action)
    assert not re.search(rf"(?<![\w-]){re.escape(old)}(?![\w-])", p.format_usage())
    ns = argparse.Namespace()
    # the value as argparse hands it over after the option's type: any will do here
    value: object = None if action.nargs == 0 else ["x"] if action.nargs in ("+", "*") else "x"
    action(p, ns, value, old)
    assert hasattr(ns, action.dest)
    if old.startswith("--no-") and "--" + old.removeprefix("--no-") in action.option_strings:
        current = "--no-" + current.removeprefix("--")  # the off spelling of an on/off flag
    assert capsys.readouterr().err == f"a3d: warning: {old} is deprecated; use {current}\n"
