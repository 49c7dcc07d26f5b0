"""What /proc says of a process, for the tests that check nothing is left behind."""

from __future__ import annotations

from pathlib import Path


def alive(pid: int) -> bool:
    """True while the process exists and is not a zombie (a zombie is dead for a test)."""
    try:
        # the command name in parentheses may hold spaces or ")": split after the last one
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
