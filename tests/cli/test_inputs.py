"""Bad invocations of every subcommand: exit 2, one line on stderr, no traceback, and
nothing started. Most run in this process through ``a3d.cli.main`` (fast); a few run
the installed entry point to prove the real process behaves the same."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from a3d.cli import main
from a3d.nav.artifacts import default_weights_dir

REPO = Path(__file__).resolve().parents[2]
A3D = [sys.executable, "-m", "a3d.cli"]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    out = {"dir": d}
    out["bin"] = d / "binary.json"
    out["bin"].write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe" * 20)
    out["empty"] = d / "empty.params"
    out["empty"].write_text("")
    out["comments"] = d / "comments.params"
    out["comments"].write_text("# Vehicle-Id Component-Id Name Value Type\n#\n# nothing\n\n")
    out["range"] = d / "range.params"
    out["range"].write_text("1\t1\tMPC_XY_VEL_MAX\t-50\t9\n")
    out["file"] = d / "plain.txt"
    out["file"].write_text("not a folder\n")
    out["log"] = d / "flight.mcap"
    out["log"].write_bytes(b"\x89MCAP0\r\n")
    out["unknown_key"] = d / "unknown.toml"
    out["unknown_key"].write_text('rout = "campus"\n')
    out["bad_value"] = d / "bad_value.toml"
    out["bad_value"].write_text("tau_s = -1.0\n")
    out["bad_toml"] = d / "bad.toml"
    out["bad_toml"].write_text("tau_s = = 3\n")
    weights = d / "weights"
    src = Path(str(default_weights_dir()))
    shutil.copytree(src, weights)
    onnx = weights / "dronet_spp_224.onnx"
    onnx.write_bytes(onnx.read_bytes()[:1000])  # truncated
    out["weights"] = weights
    return out


# (argv with {name} placeholders for the files above, what the one line must say)
BAD: list[tuple[str, str]] = [
    ("review /no/such.mcap", "does not exist"),
    ("review {log} --save /missing_dir/x.rrd", "/missing_dir"),
    ("review {log} --web --port 70000", "--port"),
    ("onboard fly --policy offload --edge nonsense", "--edge"),
    ("onboard fly --tau 0", "--tau"),
    ("onboard fly --tau-s -1", "--tau-s"),
    ("onboard fly --altitude -3", "--altitude"),
    ("onboard fly --connect udpin://0.0.0.0:99999", "1-65535"),
    ("onboard fly --policy fixed", "--action"),
    ("onboard fly --onboard-profile {bin}", "not a UTF-8 text file"),
    ("onboard fly --edge-key {bin}", "edge key"),
    ("onboard fly --config {bad_value}", "tau_s"),
    ("onboard fly --config {bad_toml}", "not valid TOML"),
    ("onboard fly --config /no/such.toml", "does not exist"),
    ("onboard fly --camera-timeout-s nan", "--camera-timeout-s"),
    ("edge serve --insecure --bind tcp://127.0.0.1:99999", "1-65535"),
    ("edge serve --insecure --bind nonsense", "tcp://HOST:PORT"),
    ("edge serve --insecure --edge-profile {bin}", "edge profile"),
    ("edge serve --insecure --edge-cores inf", "--edge-cores"),
    ("edge serve --insecure --edge-cores 1e12", "--edge-cores"),
    ("edge serve --insecure --idle-timeout-s -1", "--idle-timeout-s"),
    ("edge serve --insecure --lower-bound 3 --upper-bound 2", "--lower-bound"),
    ("edge serve", "CURVE needs --server-key"),
    ("edge serve --insecure --config {unknown_key}", "unknown setting 'rout'"),
    ("edge profile --out /missing_dir/p.json", "/missing_dir"),
    ("edge profile --out {dir}/p.json --cores-min 0", "--cores-min"),
    ("edge profile --out {dir}/p.json --cores-min 3 --cores-max 1", "--cores-max"),
    ("keys gen bad/name", "key name"),
    ("keys gen x --out {file}", "is a file"),
    ("hil run --edge-cores inf", "--edge-cores"),
    ("hil run --edge-cores 1e12", "--edge-cores"),
    ("hil run --delay-ms -50", "--delay-ms"),
    ("hil run --time-limit -5", "--time-limit"),
    ("hil run --time-limit-s 0", "--time-limit-s"),
    ("hil run --altitude -3", "--altitude"),
    ("hil run --v-max 20", "--v-max"),
    ("hil run --drones 16", "--drones"),
    ("hil run --route {bin}", "not a UTF-8 text file"),
    ("hil run --edge-profile {bin}", "not a UTF-8 text file"),
    ("hil run --kill bogus@5", "PART@SECONDS"),
    ("hil run --kill edge@-1", "--kill"),
    ("hil run --kill d3-camera@5", "no drone 'd3'"),
    ("hil run --policy fixed", "--action"),
    ("hil run --action 999/onboard --policy fixed", "--action"),
    ("hil run --from-spec {bin}", "summary"),
    ("hil run --config {unknown_key}", "did you mean route?"),
    ("hil run --weights {file}", "not a folder"),
    ("hil replay /no/such.mcap", "does not exist"),
    ("hil replay {log} --steering-tol -1", "--steering-tol"),
    ("hil autopilot --offboard-port 99999", "--offboard-port"),
    ("hil autopilot --param MPC_XY_VEL_MAX=-50", "outside PX4's range"),
    ("hil autopilot --home-lat 91", "--home-lat"),
    ("hil autopilot --params {empty}", "holds no parameters"),
    ("hil autopilot --fault bogus@3", "--fault"),
    ("hil autopilot --instance 201", "--instance"),
    ("hil fault takeover --control nonsense", "--control"),
    ("hil fault bogus", "invalid choice"),
    ("hil fault low_battery --battery-frac 2", "--battery-frac"),
    ("hil camera --rate-hz 0", "--rate-hz"),
    ("hil camera --route {bin}", "not a UTF-8 text file"),
    ("hil camera --frame-endpoint tcp://127.0.0.1:0", "--frame-endpoint"),
    ("hil link --upstream 127.0.0.1:0", "--upstream"),
    ("hil link --upstream 127.0.0.1:5570 --loss 2", "--loss"),
    ("hil link --upstream 127.0.0.1:5570 --delay-ms -50", "--delay-ms"),
    ("model info --weights /no/such/folder", "does not exist"),
    ("model info --weights {weights}", "is corrupt"),
    ("model dataset --train-frames 0", "--train-frames"),
    ("model train --epochs 0", "--epochs"),
    ("model train --data /no/such/folder", "does not exist"),
    ("model export --out {file}/x", "is a file"),
    ("model eval --frames 1", "--frames"),
    ("model eval --route {bin}", "not a UTF-8 text file"),
    ("model flight-check /no/such.mcap", "does not exist"),
    ("scheduler train --timesteps 0", "--timesteps"),
    ("scheduler train --trace-dir /no/such", "does not exist"),
    ("scheduler eval --policy bogus", "unknown policy 'bogus'"),
    ("scheduler eval --policies a3d,bogus", "unknown policy 'bogus'"),
    ("scheduler eval --edge-cores inf", "--edge-cores"),
    ("scheduler eval --rtt-s -1", "--rtt-s"),
    ("scheduler eval --onboard-profile {bin}", "not a UTF-8 text file"),
    ("scheduler traces synth --out {dir}/t -n 0", "-n"),
    ("scheduler traces synth --out {dir}/t --duration-s -5", "--duration-s"),
    ("scheduler traces fit /no/such --out {dir}/m.json", "does not exist"),
    ("profile --out /missing_dir/p.json", "/missing_dir"),
    ("profile --out {dir}/p.json --runs 2", "--runs"),
    ("params check --file {empty}", "holds no parameters"),
    ("params check --file {comments}", "holds no parameters"),
    ("params apply --file {range}", "outside PX4's range"),
    ("params apply --file {bin}", "not a UTF-8 text file"),
    ("params check --connect nonsense", "MAVSDK URL"),
    ("params check --timeout-s -1", "--timeout-s"),
    ("params export /missing_dir/x.params", "/missing_dir"),
    ("params export {dir}/x.params --file {empty}", "holds no parameters"),
    ("study latency --latency-s -1", "--latency-s"),
    ("study latency --pilot oracle", "use 'model', 'label' or 'label:K'"),
    ("hil run --pilot label:9 --clock virtual", "K must be in (0, 5]"),
    ("hil run --pilot label", "use --clock virtual"),
    ("study vmax --route {bin}", "not a UTF-8 text file"),
    ("study multi-drone --drones 0", "--drones"),
    ("study policies --policy bogus", "unknown policy 'bogus'"),
    ("study policies --policies a3d,bogus", "unknown policy 'bogus'"),
    ("study latency --out {file}", "is a file"),
    ("study vmax --workers 0", "--workers"),
    ("study epsilon --time-limit -5", "--time-limit"),
    ("hil run --no-such-option", "unrecognized arguments"),
]


def _argv(template: str, files: dict[str, Path]) -> list[str]:
    return [part.format(**{k: str(v) for k, v in files.items()}) for part in template.split()]


@pytest.mark.parametrize(("template", "says"), BAD, ids=[t for t, _ in BAD])
def test_bad_invocation_is_one_line_and_exit_2(
    template: str, says: str, files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    t0 = time.monotonic()
    rc = main(_argv(template, files))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert says in lines[0], lines[0]
    assert time.monotonic() - t0 < 30  # caught up front, not after a start-up


@pytest.mark.parametrize(
    "args",
    [
        ["onboard", "fly", "--policy", "offload", "--edge", "nonsense"],
        ["edge", "serve", "--bind", "tcp://127.0.0.1:99999", "--insecure"],
        ["hil", "run", "--edge-cores", "inf"],
        ["review", "README.md", "--save", "/missing_dir/x.rrd"],
    ],
)
def test_the_real_entry_point_exits_2_at_once(args: list[str]) -> None:
    run = subprocess.run([*A3D, *args], cwd=REPO, capture_output=True, text=True, timeout=60)
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert run.returncode == 2, run.stderr
    assert len(lines) == 1 and "error" in lines[0], run.stderr
    assert run.stdout == ""
