"""The red-team cases of issue 34, typed as a careless or hostile user would: each is
refused with one line and exit 2 before anything starts, and no file is lost (every
file the command was not made for comes out byte for byte as it went in). The case
number of the issue is the first column of each table."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest

from a3d import msgs
from a3d.cli import main
from a3d.flight_log import FlightLogReader, FlightLogWriter
from a3d.safe_output import partial_path
from tests.hil.test_flight import ROUTE

FAST = "--clock virtual --time-limit-s 3 --route {route}"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("careless")
    out = {"dir": d}
    out["route"] = d / "straight.json"
    out["route"].write_text(json.dumps(ROUTE))
    out["log"] = d / "X.mcap"
    w = FlightLogWriter(out["log"], metadata={"route": "test"}, monotonic_ns=0)
    for i in range(20):
        w.write("/control/setpoint", msgs.VelocitySetpoint(timestamp_ns=i * 10**8))
    w.close()
    out["toml"] = d / "settings.toml"
    out["toml"].write_text("altitude = 3.0\n")
    (d / "settings.key").write_text("an earlier public key")
    out["rrd"] = d / "earlier.rrd"
    out["rrd"].write_bytes(b"an earlier recording")
    out["crashed"] = d / "crashed.mcap"
    partial_path(out["crashed"]).write_bytes(out["log"].read_bytes()[:300])
    out["fleet"] = d / "fleet.mcap"
    (d / "fleet-d1.mcap").write_bytes(b"drone 1 of an earlier flight")
    for name, length, n in (("long", 2e4, 3), ("longest", 1e5, 1), ("huge", 1e12, 1)):
        out[name] = d / f"{name}.json"
        out[name].write_text(json.dumps({**ROUTE, "centreline": [
            {"type": "straight", "length_m": length}] * n}))  # fmt: skip
    out["many"] = d / "many.json"
    out["many"].write_text(json.dumps({**ROUTE, "centreline": [
        {"type": "straight", "length_m": 4.0}] * 20_000}))  # fmt: skip
    out["deep"] = d / "deep.json"
    out["deep"].write_text("[" * 100_000)
    out["deep_toml"] = d / "deep.toml"
    out["deep_toml"].write_text("route = " + "[" * 100_000)
    out["nospec"] = d / "nospec.json"
    out["nospec"].write_text('{"nospec": 1}')
    out["misspelt"] = d / "misspelt.json"
    out["misspelt"].write_text(json.dumps({"spec": {"route": "campus", "v_maxx_m_s": 5.0}}))
    out["latency_dir"] = d / "latency"
    _study_folder(out["latency_dir"], "latency --latency-s 0.2")
    return out


def _study_folder(out: Path, study_args: str) -> None:
    """A results folder as ``a3d study STUDY_ARGS`` leaves it (its identity and a row)."""
    from a3d.cli import build_parser
    from a3d.options.settings import build
    from studies.grid import STUDIES, grid_identity
    from studies.settings import StudySettings
    from studies.store import FolderIdentity, ResultStore

    ns = build_parser().parse_args(["study", *study_args.split(), "--out", str(out)])
    study = STUDIES[ns.study]
    opts = build(StudySettings, ns).options(study)
    store = ResultStore(out)
    with store.opened(FolderIdentity(ns.study, grid_identity(study, opts))):
        store.append({"key": "k", "status": "failed", "summary": None, "error": "x"})


def _digest(files: dict[str, Path]) -> dict[str, str]:
    return {
        str(p.relative_to(files["dir"])): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(files["dir"].rglob("*"))
        if p.is_file()
    }


# (case, argv with {name} placeholders, what the one line must say)
REFUSED: list[tuple[int, str, str]] = [
    (1, "review {log} --save {log}", "own input"),
    (1, "review {log} --save {log} --overwrite", "own input"),
    (1, "review {log} --save {dir}/./X.mcap --overwrite", "own input"),
    (1, "review {log} --save {rrd}", "already exists"),
    (2, f"hil run {FAST} --log {{toml}}", "settings.toml already exists"),
    (2, f"hil run {FAST} --log {{toml}} --config {{toml}} --overwrite", "own input"),
    (2, f"hil run {FAST} --log {{route}} --overwrite", "own input"),
    (2, f"hil run {FAST} --log {{log}}", "X.mcap already exists"),
    (2, f"hil run {FAST} --log {{crashed}}", "crashed.mcap.partial exists"),
    (2, f"hil run {FAST} --drones 2 --log {{fleet}}", "fleet-d1.mcap already exists"),
    (2, "hil run --log {log}", "X.mcap already exists"),
    (2, "onboard fly --log {log}", "X.mcap already exists"),
    (2, "onboard fly --log {toml} --config {toml} --overwrite", "own input"),
    (6, f"hil run {FAST} --route {{long}}", "60,000 m long; a route is at most 50,000 m"),
    (6, f"hil run {FAST} --route {{longest}}", "length_m: expected a number <= 50000"),
    (6, f"hil run {FAST} --route {{huge}}", "length_m: expected a number <= 50000"),
    (6, f"hil run {FAST} --route {{many}}", "centreline: at most 10,000 items, got 20,000"),
    (6, f"hil run {FAST} --route {{deep}}", "nested 100,000 levels deep"),
    (6, "hil run --clock virtual --config {deep_toml}", "nested 100,000 levels deep"),
    (6, "hil run --clock virtual --from-spec {deep}", "nested 100,000 levels deep"),
    (6, "onboard fly --onboard-profile {deep}", "nested 100,000 levels deep"),
    (6, "study latency --route {long}", "a route is at most 50,000 m"),
    (7, "hil run --from-spec {nospec}", "unknown setting (no spec object"),
    (7, "hil run --from-spec {misspelt}", "spec.v_maxx_m_s; did you mean v_max_m_s?"),
    (9, "hil run --clock virtual --action 224/edge-q60", "is the action of --policy fixed"),
    (9, "onboard fly --action 224/edge-q60", "is the action of --policy fixed"),
    (9, "study policies --policy a3d --action 448/edge-q60", "this study does not fly"),
    (9, "hil run --clock virtual --netem", "--netem shapes a real link"),
    (9, "hil run --clock virtual --delay-ms 50", "--delay-ms sets the real-time link"),
    (9, "hil run --clock virtual --insecure", "in virtual time there is no link to secure"),
    (9, "hil run --clock virtual --pilot label:near=20,far=5", "near (20 m) must be closer"),
    (9, "hil run --clock virtual --pilot label:near=20", "than far (16 m)"),
    (11, "hil run --trace const:-5", "bandwidth must be >= 0"),
    (11, "hil run --drones 2 --trace const:2 --trace const:-5", "bandwidth must be >= 0"),
    (12, "review {log} --web --bind not_an_address", "expected an IP address"),
    (12, "study latency --executor ray --out {dir}/ray", "--executor ray needs --ray-address"),
    (12, "study latency --workers 2 --executor ray --ray-address h:1", "--workers is for"),
    (12, "hil run --clock virtual --time-limit-s inf", "a finite number and > 0 s, got inf"),
    (2, "profile --out {toml}", "settings.toml already exists"),
    (2, "edge profile --out {toml}", "settings.toml already exists"),
    (2, "params export {toml}", "settings.toml already exists"),
    (12, "keys gen a b a --out {dir}/keys", "key name 'a' given twice"),
    (12, "keys gen new settings --out {dir}", "settings.key or"),  # all checked first
    (12, "model train --resume --preset scratch --out {dir}", "nothing to resume in"),
    (5, "study policies --out {latency_dir}", "holds the latency study's flights"),
    (5, "study latency --v-max 4.5 --out {latency_dir}", "v_max_m_s=3.0 there, 4.5 now"),
    (5, "study latency --out {dir}", "not a study's results folder"),
]


@pytest.mark.parametrize(("case", "template", "says"), REFUSED, ids=[t for _, t, _ in REFUSED])
def test_refused_at_once_and_nothing_lost(
    case: int, template: str, says: str, files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    before = _digest(files)
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in template.split()]
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, f"case {case}: {err}"
    assert len(lines) == 1 and "Traceback" not in err, err
    assert says in lines[0], lines[0]
    assert _digest(files) == before  # nothing written, nothing replaced


def test_overwrite_replaces_an_earlier_log_whole(tmp_path: Path) -> None:
    route = tmp_path / "straight.json"
    route.write_text(json.dumps(ROUTE))
    log = tmp_path / "f.mcap"
    log.write_bytes(b"an earlier flight's log")
    argv = ["hil", "run", *FAST.format(route=route).split(), "--log", str(log), "--overwrite"]
    assert main(argv) == 0
    assert FlightLogReader(log).count("/sim/vehicle_pose") > 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap", "straight.json"]


def _chunk_middles(b: bytes) -> list[int]:
    """The middle byte of each chunk of a whole MCAP file (walking its records)."""
    out, pos = [], 8
    while pos + 9 <= len(b) and b[pos] != 0x0F:  # up to the data section's end
        length = int.from_bytes(b[pos + 1 : pos + 9], "little")
        if b[pos] == 0x06:
            out.append(pos + 9 + length // 2)
        pos += 9 + length
    return out


@pytest.fixture(scope="module")
def damaged(files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A flight log with frames, then copies of it: 4 KiB zeroed mid-file, bits flipped
    in one chunk, and bits flipped in every chunk (no frame left)."""
    d = tmp_path_factory.mktemp("damaged")
    flown = d / "flown.mcap"
    argv = f"hil run {FAST} --log-frames png --log {flown}".format(route=files["route"]).split()
    assert main(argv) == 0
    whole = flown.read_bytes()
    chunks = _chunk_middles(whole)
    assert len(chunks) >= 4, chunks
    out = {"dir": d, "route": files["route"]}
    mid = len(whole) // 2
    out["zeroed"] = d / "zeroed.mcap"
    out["zeroed"].write_bytes(whole[:mid] + bytes(4096) + whole[mid + 4096 :])
    flipped = bytearray(whole)
    flipped[chunks[len(chunks) // 2]] ^= 0xFF
    out["flipped"] = d / "flipped.mcap"
    out["flipped"].write_bytes(bytes(flipped))
    ruined = bytearray(whole)
    for at in chunks:
        ruined[at] ^= 0xFF
    out["ruined"] = d / "ruined.mcap"
    out["ruined"].write_bytes(bytes(ruined))
    return out


# (case, argv, exit code, what the one line about the damage says)
DAMAGED: list[tuple[int, str, int, str]] = [
    (10, "review {zeroed} --save {dir}/zeroed.rrd", 0, "damaged at byte"),
    (10, "review {flipped} --save {dir}/flipped.rrd", 0, "its checksum fails"),
    (10, "model flight-check {zeroed} --route {route}", 0, "damaged at byte"),
    (10, "model flight-check {flipped} --route {route}", 0, "its checksum fails"),
    (10, "hil replay {flipped}", 1, "its checksum fails"),  # goes on; the lost part differs
    (10, "hil replay {ruined}", 2, "no readable frames (/camera/image): nothing to replay (log "),
]


@pytest.mark.parametrize(
    ("case", "template", "code", "says"), DAMAGED, ids=[t for _, t, _, _ in DAMAGED]
)
def test_a_damaged_log_is_read_up_to_the_damage_and_on(
    case: int,
    template: str,
    code: int,
    says: str,
    damaged: dict[str, Path],
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    argv = [a.format(**{k: str(v) for k, v in damaged.items()}) for a in template.split()]
    rc = main(argv)
    out, err = capsys.readouterr()
    warned = [r.getMessage() for r in caplog.records if "damaged at byte" in r.getMessage()]
    said = warned + err.splitlines()
    assert rc == code, f"case {case}: {err}"
    assert "Traceback" not in err, err
    assert len(warned) == 1, warned  # said once, in one line: where (byte, time) and why
    assert re.search(r"damaged at byte [\d,]+ \((after )?t = [\d.]+", warned[0]), warned[0]
    assert any(says in line for line in said), said
    if code == 0:
        assert out.strip()  # and went on with what is readable


def test_a_missing_ray_is_refused_before_the_results_folder_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Case 12: no logs/ or study.json of a study that cannot run."""
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else find_spec(name, *a)
    )
    out = tmp_path / "study"
    argv = ["study", "latency", "--executor", "ray", "--ray-address", "127.0.0.1:6379"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err.startswith("a3d: error: --executor ray needs Ray: ray is not installed")
        and "\n" not in err
    )
    assert not out.exists()


def test_edge_none_means_everything_on_board() -> None:
    """Case 12: the help offers ``--edge none``; it is taken, as no edge."""
    from a3d.cli import build_parser
    from a3d.options.settings import build
    from onboard.config import OnboardConfig

    ns = build_parser().parse_args(["onboard", "fly", "--edge", "none"])
    assert (
        build(OnboardConfig, ns, derived={"log_path": lambda kw: Path("x.mcap")}).edge_endpoint
        is None
    )


@pytest.mark.parametrize(
    ("bind", "warns"), [("0.0.0.0", True), ("::", True), ("127.0.0.1", False), ("localhost", False)]
)
def test_review_web_on_a_network_address_warns(
    bind: str,
    warns: bool,
    files: dict[str, Path],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    """Case 12: serving a flight log beyond loopback says so, in one line, as the edge's
    --insecure does (the viewer itself is not started here)."""
    import contextlib

    from a3d.review import viewer

    @contextlib.contextmanager
    def serve(rrd: Path, bind: str, web: int, grpc: int):  # type: ignore[no-untyped-def]
        yield viewer.WebViewer(viewer.viewer_url(bind, web, grpc), web, grpc, None)  # type: ignore[arg-type]

    monkeypatch.setattr(viewer, "serve_web", serve)
    monkeypatch.setattr(viewer, "wait_for_interrupt", lambda proc: True)
    argv = ["review", str(files["log"]), "--web", "--bind", bind, "--save", str(tmp_path / "r.rrd")]
    assert main(argv) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "WARNING" in line]
    assert len(err) == (1 if warns else 0), err
    if warns:
        assert "not loopback" in err[0] and "anyone who can reach this machine" in err[0]
