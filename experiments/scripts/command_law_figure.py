"""Distance against v_max from several one-speed studies (one ``a3d study latency
--latency-s L --v-max V`` results folder per speed), drawn with the studies runner's
figure (studies.figure.study_figure, the vmax study's axes).

    .venv/bin/python experiments/scripts/command_law_figure.py OUT.png DIR [DIR ...]

Each folder's summary.json cells become points at the v_max their flights flew (read
from the folder's rows), one line per route and command law.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from studies.figure import study_figure
from studies.summary import CellSummary


def cells_of(folder: Path) -> list[CellSummary]:
    rows = [json.loads(line) for line in (folder / "rows.jsonl").read_text().splitlines()]
    speeds = {r["summary"]["spec"]["v_max_m_s"] for r in rows if r.get("summary")}
    if len(speeds) != 1:
        raise SystemExit(f"{folder}: flights at {sorted(speeds)} m/s, not one v_max")
    v = float(speeds.pop())
    out = []
    for c in json.loads((folder / "summary.json").read_text()):
        fields = {f.name for f in dataclasses.fields(CellSummary)}
        kw: dict[str, Any] = {
            k: (float("nan") if c.get(k) is None else c.get(k)) for k in fields if k in c
        }
        kw.update(flights=c["n"], failed=0, qon_ci95_lo=float("nan"))
        kw.update(qon_ci95_hi=float("nan"), offload_ratio_mean=0.0)
        kw.update(x_name=f"v_max_m_s@{c['x_name']}={c['x']:g}", x=v)
        out.append(CellSummary(**kw))
    return out


def main(argv: list[str]) -> int:
    out, folders = Path(argv[0]), [Path(a) for a in argv[1:]]
    cells = [c for f in folders for c in cells_of(f)]
    print(study_figure("vmax", cells, out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
