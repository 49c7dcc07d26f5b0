"""``a3d study NAME``: the paper's closed-loop flight experiments as reproducible sweeps.

Its options are the fields of :class:`~studies.settings.StudySettings`, each study with
those it has. Heavy imports (the flight, torch, Ray, matplotlib) happen inside the
handler so that ``a3d --help`` stays fast and needs none of them.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from typing import Any

from a3d.options.settings import add_config_options, add_options, build
from studies.grid import STUDIES, StudyDef
from studies.settings import StudySettings, default_out_dir, study_fields


def _add_study(sub: argparse._SubParsersAction[Any], s: StudyDef) -> None:
    p = sub.add_parser(
        s.name,
        help=s.help,
        description=f"{s.help[0].upper()}{s.help[1:]}. Every flight is a virtual-time "
        "flight (`a3d hil run --clock virtual`); its row is kept in --out keyed by its spec, "
        "so a rerun flies only what is missing and a killed study resumes.",
    )
    fields = study_fields(s)
    add_options(
        p,
        StudySettings,
        skip=[f for f in StudySettings.__dataclass_fields__ if f not in fields],
        helps={"policies": "a scheduler policy, the drones'; repeatable"}
        if s.name == "multi-drone"
        else {},
        shown_defaults={"policies": s.default_policies, "out": str(default_out_dir(s.name))},
    )
    add_config_options(p, example="seeds = 20")
    p.set_defaults(func=_cmd_study, study=s.name)


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "study",
        help="closed-loop studies: sweeps of virtual-time flights with 95%% intervals",
        description="The paper's flight experiments as grids of virtual-time flights over "
        "seeds, run on local worker processes or a Ray cluster; each writes its rows, "
        "summary, figure and report to --out.",
    )
    ssub = p.add_subparsers(dest="study_name", metavar="STUDY", required=True)
    for s in STUDIES.values():
        _add_study(ssub, s)


def _cmd_study(ns: argparse.Namespace) -> int:
    from studies.executors import make_executor
    from studies.run import result_text, run_study
    from studies.settings import check_grid

    study = STUDIES[ns.study]
    settings: StudySettings = build(StudySettings, ns)
    opts = settings.options(study)
    check_grid(opts)
    executor = make_executor(settings.executor, settings.workers, settings.ray_address)
    out = settings.out_dir(study)
    result = run_study(
        study,
        opts,
        out,
        executor,
        epsilons=settings.epsilons(study),
        command="a3d " + shlex.join(sys.argv[1:]),
        quiet=settings.quiet,
    )
    print(result_text(result, as_json=settings.json), flush=True)
    return 0
