"""Writing a command's outputs without losing a file: one rule for every writer.

* **Refuse what the output was not made for** (:func:`check_new_output`): an existing
  file is kept unless the user said ``--overwrite``; a file the command reads (the
  flight log under review, the route, the config) is never written, whatever the flags
  (same inode, so a symlink or a second spelling of the path is caught too); a log that
  a crashed flight left (``NAME.partial``) counts as existing.
* **Whole or not at all** (:func:`atomic_output`, :func:`write_atomic`): the bytes go to a
  temporary file in the same folder, are synced, and the file is moved into place by
  one rename, so a crash leaves the old file or the new one, never half of each. Without
  ``overwrite`` the move itself refuses a file that appeared meanwhile (a hard link,
  which fails on an existing name, instead of a rename, which replaces it).

A log written live (a flight) is the exception: it must be readable after a crash, so
it is written under ``NAME.partial`` (:data:`PARTIAL_SUFFIX`) and published under its
name by :func:`publish` when it is closed. A crashed flight's ``.partial`` stays where
it was for review and replay.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from a3d.errors import ConfigError

#: The name a live log has until it is closed whole: ``flight.mcap.partial``.
PARTIAL_SUFFIX = ".partial"
_TEMP_PREFIX = ".a3d-tmp-"


class OutputExists(ConfigError):
    """An output would replace a file the user did not ask to replace."""


def partial_path(path: str | Path) -> Path:
    """Where a live log is written until it is closed: ``PATH.partial``."""
    p = Path(path)
    return p.with_name(p.name + PARTIAL_SUFFIX)


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether ``a`` and ``b`` are the same existing file (same device and inode)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_new_output(
    path: str | Path,
    what: str,
    *,
    overwrite: bool = False,
    inputs: Iterable[str | Path | None] = (),
    flag: str = "",
    live: bool = False,
) -> Path:
    """``path`` if the command may write it; else an :class:`OutputExists` naming why.

    ``inputs``: the files the command reads (never written, even with ``overwrite``);
    ``flag``: the option that named ``path`` (for the hint); ``live``: a log written
    under ``PATH.partial`` until closed, whose leftover also counts as existing.
    """
    p = Path(path)
    named = f"{flag} {p}" if flag else str(p)
    for src in inputs:
        if src is not None and same_file(p, src):
            raise OutputExists(f"{named}: that is the {what}'s own input {src}; write elsewhere")
    if p.is_dir():
        raise OutputExists(f"{named}: is a folder, not a {what} file")
    if overwrite:
        return p
    if p.exists() or p.is_symlink():
        raise OutputExists(
            f"{named} already exists; give another name, or --overwrite to replace it"
        )
    part = partial_path(p)
    if live and part.exists():
        raise OutputExists(
            f"{named}: {part} exists, the log of a flight that ended without closing it "
            "(review or replay it as it is); move it away, or --overwrite to replace it"
        )
    return p


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):  # not every filesystem syncs a folder
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def publish(temp: str | Path, path: str | Path, *, overwrite: bool) -> None:
    """Move the finished ``temp`` to ``path`` in one step (same folder). Without
    ``overwrite`` an existing ``path`` is kept and :class:`OutputExists` raised."""
    t, p = Path(temp), Path(path)
    if overwrite:
        os.replace(t, p)
    else:
        try:
            os.link(t, p)  # fails on an existing name, where rename would replace it
        except FileExistsError:
            raise OutputExists(
                f"{p} appeared while it was being written; the new one is kept as {t}"
            ) from None
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK, errno.ENOSYS):
                raise
            # No hard links here (FAT, some network shares): check, then rename.
            if p.exists():
                raise OutputExists(
                    f"{p} appeared while it was being written; the new one is kept as {t}"
                ) from None
            os.replace(t, p)
        else:
            t.unlink()
    _fsync_dir(p.parent)


@contextlib.contextmanager
def atomic_output(path: str | Path, *, overwrite: bool = True) -> Iterator[IO[bytes]]:
    """A binary file to write ``path`` through: a temporary file beside it, synced and
    moved to ``path`` when the block ends without an error, removed when it raises."""
    path = Path(path)
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    temp = temp_name(path, f"{os.getpid()}-{secrets.token_hex(4)}")
    # 0o666 less the umask, as the output itself would get (mkstemp's would be 0600)
    fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        publish(temp, path, overwrite=overwrite)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, data: bytes | str, *, overwrite: bool = True) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` whole, or leave what was there."""
    with atomic_output(path, overwrite=overwrite) as f:
        f.write(data.encode("utf-8") if isinstance(data, str) else data)


def temp_name(path: str | Path, tag: str) -> Path:
    """A hidden name beside ``path`` for a file that becomes ``path`` (``tag`` says who
    writes it, so two writers of one output never share it)."""
    p = Path(path)
    return p.with_name(f"{_TEMP_PREFIX}{p.name}.{tag}")
