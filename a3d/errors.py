"""Errors a user can act on.

Code raises :class:`A3DError` (or a subclass) with a message that names the problem and,
where it can, the file, line or value at fault. The CLI prints the message, not a
traceback.
"""

from __future__ import annotations


class A3DError(Exception):
    """An error whose message is meant for the user."""


class ConfigError(A3DError):
    """A bad file, option or value given by the user."""


class InputError(A3DError):
    """A bad input at run time: an image of the wrong size, a corrupt frame."""
