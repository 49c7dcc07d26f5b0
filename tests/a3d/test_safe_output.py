"""The one rule for outputs: refuse what they were not made for, write whole or not."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from a3d.safe_output import (
    OutputExists,
    atomic_output,
    check_new_output,
    partial_path,
    publish,
    write_atomic,
)


def test_an_existing_file_is_refused_unless_overwrite(tmp_path: Path) -> None:
    f = tmp_path / "settings.toml"
    f.write_text("tau_s = 5.0\n")
    with pytest.raises(OutputExists, match=r"--log .*settings.toml already exists.*--overwrite"):
        check_new_output(f, "flight log", flag="--log")
    assert check_new_output(f, "flight log", overwrite=True) == f
    assert check_new_output(tmp_path / "new.mcap", "flight log") == tmp_path / "new.mcap"


def test_an_input_is_never_an_output_even_with_overwrite(tmp_path: Path) -> None:
    log = tmp_path / "X.mcap"
    log.write_bytes(b"log")
    link = tmp_path / "link.mcap"
    link.symlink_to(log)
    for out in (log, link, tmp_path / "." / "X.mcap"):
        with pytest.raises(OutputExists, match="own input"):
            check_new_output(out, "recording", overwrite=True, inputs=[log])


def test_a_crashed_flights_partial_log_counts_as_existing(tmp_path: Path) -> None:
    log = tmp_path / "f.mcap"
    partial_path(log).write_bytes(b"half a flight")
    with pytest.raises(OutputExists, match=r"f.mcap.partial exists"):
        check_new_output(log, "flight log", live=True)
    check_new_output(log, "flight log", live=False)  # only a live log leaves one
    check_new_output(log, "flight log", live=True, overwrite=True)


def test_a_folder_is_no_file(tmp_path: Path) -> None:
    with pytest.raises(OutputExists, match="is a folder"):
        check_new_output(tmp_path, "recording", overwrite=True)


def test_atomic_output_leaves_the_old_file_when_the_writer_fails(tmp_path: Path) -> None:
    f = tmp_path / "summary.json"
    f.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(f) as out:
        out.write(b"new, half")
        raise RuntimeError("crash")
    assert f.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]  # no temp left
    write_atomic(f, "new")
    assert f.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_atomic_output_gets_the_usual_file_mode(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        write_atomic(tmp_path / "a.json", "{}")
    finally:
        os.umask(umask)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644


def test_publish_without_overwrite_keeps_a_file_that_appeared(tmp_path: Path) -> None:
    temp, dest = tmp_path / "t", tmp_path / "d"
    temp.write_text("new")
    dest.write_text("theirs")
    with pytest.raises(OutputExists, match="kept as"):
        publish(temp, dest, overwrite=False)
    assert dest.read_text() == "theirs" and temp.read_text() == "new"
    publish(temp, dest, overwrite=True)
    assert dest.read_text() == "new" and not temp.exists()


def test_a_sigkill_mid_write_leaves_the_old_file_whole(tmp_path: Path) -> None:
    """A process killed while it writes through atomic_output: the file is the old
    one, byte for byte."""
    f = tmp_path / "big.bin"
    f.write_bytes(b"old" * 1000)
    code = (
        "import os, sys\n"
        "from a3d.safe_output import atomic_output\n"
        f"with atomic_output({str(f)!r}) as out:\n"
        "    out.write(b'x' * (1 << 20)); out.flush()\n"
        "    print('writing', flush=True)\n"
        "    os.kill(os.getpid(), 9)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == -9 and "writing" in run.stdout, run.stderr
    assert f.read_bytes() == b"old" * 1000
