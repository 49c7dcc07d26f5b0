"""A study's results directory: one JSON line per flight, appended as flights end.

Layout of ``--out DIR`` (one directory per study, as Ray Tune's experiment directory):

* ``rows.jsonl``: one row per finished or failed flight, keyed by the flight's key; a
  later row for the same key replaces an earlier one (a failed flight flown again);
* ``logs/KEY.mcap``: each flight's log (``KEY-dN.mcap`` per drone of a multi-drone flight);
* ``summary.json``, ``summary.csv``, ``STUDY.png``, ``report.md``: written at the end.

Each row is flushed and synced before the next flight is counted, so a study killed at
any moment loses at most the flights in the air; a half-written last line (killed
mid-write) is skipped on reading.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError

log = logging.getLogger(__name__)

ROWS_FILE = "rows.jsonl"
LOG_DIR = "logs"


class ResultStore:
    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.rows_path = out_dir / ROWS_FILE
        self.log_dir = out_dir / LOG_DIR

    def prepare(self) -> None:
        try:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot make the study directory {self.out_dir}: {exc}") from None

    def log_path(self, key: str) -> Path:
        return self.log_dir / f"{key}.mcap"

    def load(self) -> dict[str, dict[str, Any]]:
        """Every flight's latest row by key (none yet: empty)."""
        rows: dict[str, dict[str, Any]] = {}
        if not self.rows_path.exists():
            return rows
        with self.rows_path.open() as f:
            for lineno, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                    key = row["key"]
                except (json.JSONDecodeError, KeyError, TypeError):
                    log.warning(
                        "%s:%d: not a study row (cut short?), skipped", self.rows_path, lineno
                    )
                    continue
                rows[str(key)] = row
        return rows

    def append(self, row: dict[str, Any]) -> None:
        line = json.dumps(row, sort_keys=True, allow_nan=False) + "\n"
        with self.rows_path.open("a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
