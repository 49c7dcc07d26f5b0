"""Flight configs: ``--config`` (TOML/JSON) and ``--from-spec`` (a ``--json`` summary's
spec) under the command line, for ``hil run``, ``onboard fly`` and ``edge serve``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from a3d.cli import build_parser
from a3d.errors import ConfigError
from a3d.options.output import Output
from a3d.options.settings import build
from groundstation.allocator import AllocatorKind
from groundstation.config import EdgeServerConfig
from onboard.config import OnboardConfig
from sim.flight.spec import DroneSummary, FlightSpec, FlightSummary


def _ns(*argv: str) -> Any:
    return build_parser().parse_args(list(argv))


def test_a_toml_config_under_the_command_line(tmp_path: Path) -> None:
    cfg = tmp_path / "flight.toml"
    cfg.write_text(
        'route = "coastline"\npolicy = "dynamic"\nv_max = 2.0\ntime_limit_s = 90.0\n'
        'trace = ["const:2", "const:4"]\nkill = ["edge@20"]\ndrones = 2\n'
        'device_profile = "jetson_nano"\n'  # an old spelling, as on the command line
    )
    spec = build(FlightSpec, _ns("hil", "run", "--config", str(cfg), "--v-max", "2.5"))
    assert (spec.route, spec.policy, spec.time_limit_s, spec.drones) == (
        "coastline",
        "dynamic",
        90.0,
        2,
    )
    assert spec.v_max_m_s == 2.5  # the command line wins
    assert spec.traces == ("const:2", "const:4") and spec.kills == (("edge", 20.0),)
    assert spec.device_profile == "jetson_nano"
    again = build(FlightSpec, _ns("hil", "run", "--config", str(cfg), "--trace", "const:1"))
    assert again.traces == ("const:1",)  # a list on the command line replaces the file's
    cfg.write_text('route = "coastline"\njson = true\n')  # a key of the printing options
    ns = _ns("hil", "run", "--config", str(cfg))
    assert build(FlightSpec, ns).route == "coastline" and build(Output, ns).json is True


def test_the_command_law_from_a_config_and_the_command_line(tmp_path: Path) -> None:
    cfg = tmp_path / "law.toml"
    cfg.write_text('command_law = "dronet"\nyaw_gain = 0.8\n')
    spec = build(FlightSpec, _ns("hil", "run", "--config", str(cfg)))
    assert (spec.command_law, spec.yaw_gain_per_s) == ("dronet", 0.8)
    assert build(FlightSpec, _ns("hil", "run")).command_law == "pursuit"  # the default
    onboard = build(OnboardConfig, _ns("onboard", "fly", "--config", str(cfg)))
    assert onboard.command_law == "dronet"
    flown = build(OnboardConfig, _ns("onboard", "fly", "--command-law", "pursuit"))
    assert flown.command_law == "pursuit"
    cfg.write_text('command_law = "carrot"\n')
    with pytest.raises(ConfigError, match="command_law"):
        build(FlightSpec, _ns("hil", "run", "--config", str(cfg)))


def _summary(spec: FlightSpec, tmp: Path) -> Path:
    d = DroneSummary("d0", spec.route, spec.policy, spec.traces[0], True, "ok", "end", 1.0,
                     2.0, 3, 0.9, 1.0, 2.0, 0.5, 0, str(tmp / "x.mcap"))  # fmt: skip
    path = tmp / "summary.json"
    path.write_text(FlightSummary.of(spec, [d]).to_json())
    return path


def test_from_spec_repeats_a_flight_and_the_command_line_overrides(tmp_path: Path) -> None:
    original = FlightSpec(
        route="coastline",
        policy="fixed",
        action="224/edge-q60",
        traces=("const:3", "synthetic:7x0.5"),
        v_max_m_s=2.0,
        drones=2,
        clock="real",  # --insecure is a real link's
        time_limit_s=50.0,
        kills=(("edge", 20.0), ("d1-camera", 5.0)),
        insecure=True,
        seed=4,
        log=tmp_path / "old.mcap",
    )
    path = _summary(original, tmp_path)
    again = build(FlightSpec, _ns("hil", "run", "--from-spec", str(path)))
    assert again == dataclasses.replace(original, log=None)  # a new flight, a new log
    changed = build(FlightSpec, _ns("hil", "run", "--from-spec", str(path), "--seed", "9"))
    assert changed == dataclasses.replace(original, log=None, seed=9)


def test_from_spec_of_a_forced_latency_flight(tmp_path: Path) -> None:
    original = FlightSpec(forced_latency_s=0.3, clock="virtual")
    again = build(FlightSpec, _ns("hil", "run", "--from-spec", str(_summary(original, tmp_path))))
    assert again == original


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ('rout = "campus"\n', "unknown setting 'rout'; did you mean route?"),
        ("v_max = -1\n", "v_max: must be within (0, 10] m/s, got -1"),
        ("drones = 2.5\n", "drones: expected an integer"),
        ('netem = "yes"\n', "netem: expected true or false"),
        ('clock = "fast"\n', "clock: 'fast' is not one of real, virtual"),
        ("v_max = 2\nv-max = 3\n", "unknown setting 'v-max'"),
        ("time_limit_s = 5\ntime_limit = 6\n", "repeats a setting"),
    ],
)
def test_a_bad_config_names_its_file_and_key(tmp_path: Path, text: str, says: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(ConfigError) as err:
        build(FlightSpec, _ns("hil", "run", "--config", str(cfg)))
    assert str(err.value).startswith(str(cfg)) and says in str(err.value)


def test_onboard_config_file_names_the_log_by_its_drone(tmp_path: Path) -> None:
    cfg = tmp_path / "drone.toml"
    cfg.write_text(
        'drone_id = "d7"\nconnect = "serial:///dev/ttyACM0:921600"\ntau_s = 2.0\n'
        'edge = "tcp://edge:5570"\nmeta = ["site=field"]\nbring_up = false\n'
    )
    ns = _ns("onboard", "fly", "--config", str(cfg), "--tau", "3")
    cfg_built = build(OnboardConfig, ns, derived={"log_path": lambda kw: Path(kw["drone_id"])})
    assert cfg_built.drone_id == "d7" and cfg_built.tau_s == 3.0
    assert cfg_built.connect_url == "serial:///dev/ttyACM0:921600"
    assert cfg_built.edge_endpoint == "tcp://edge:5570" and cfg_built.bring_up is False
    assert cfg_built.metadata == (("site", "field"),) and cfg_built.log_path == Path("d7")
    ns = _ns(
        "onboard", "fly", "--config", str(cfg), "--bring-up", "--log", str(tmp_path / "a.mcap")
    )
    built = build(OnboardConfig, ns, derived={"log_path": lambda kw: Path("unused")})
    assert built.bring_up is True and built.log_path == tmp_path / "a.mcap"


def test_edge_config_json_with_old_and_new_keys(tmp_path: Path) -> None:
    cfg = tmp_path / "edge.json"
    cfg.write_text(
        json.dumps(
            {
                "insecure": True,
                "idle_timeout": 12,
                "edge_cores": 3,
                "allocator": "even",
                "max_jpeg_bytes": 4096,
                "allow_drone": ["d1", "d2"],
            }
        )
    )
    edge = build(EdgeServerConfig, _ns("edge", "serve", "--config", str(cfg), "--tau-s", "2"))
    edge.validate()
    assert (edge.idle_timeout_s, edge.total_cores, edge.tau_s) == (12.0, 3.0, 2.0)
    assert edge.allocator is AllocatorKind.EVEN and edge.limits.max_jpeg_bytes == 4096
    assert edge.allowed_drones == frozenset({"d1", "d2"})


def test_a_study_config_file_and_the_flight_defaults(tmp_path: Path) -> None:
    from studies.grid import STUDIES
    from studies.settings import StudySettings

    cfg = tmp_path / "study.toml"
    cfg.write_text('seeds = 3\nroute = ["campus", "coastline"]\nv_max = [2.0, 4.0]\n')
    s = build(StudySettings, _ns("study", "vmax", "--config", str(cfg), "--seeds", "5"))
    assert (s.seeds, s.routes, s.v_max_values_m_s) == (5, ("campus", "coastline"), (2.0, 4.0))
    opts = s.options(STUDIES["vmax"])
    assert opts.values == (2.0, 4.0) and opts.policies == STUDIES["vmax"].default_policies
    # What a study does not sweep is the flight's own default, declared once (FlightSpec).
    plain = build(StudySettings, _ns("study", "latency")).options(STUDIES["latency"])
    spec = FlightSpec()
    assert (plain.base.v_max_m_s, plain.base.edge_cores) == (spec.v_max_m_s, spec.edge_cores)
    assert plain.values == STUDIES["latency"].default_values
    # v_max is the swept values in the vmax study, the flights' one elsewhere
    cfg.write_text("v_max = 2.0\n")
    one = build(StudySettings, _ns("study", "latency", "--config", str(cfg)))
    assert one.options(STUDIES["latency"]).base.v_max_m_s == 2.0
    cfg.write_text("edge_cores = 3.0\n")
    with pytest.raises(ConfigError, match="unknown setting 'policy'"):
        cfg.write_text('policy = "a3d"\n')  # the latency study fixes its policy
        build(StudySettings, _ns("study", "latency", "--config", str(cfg)))


def test_a_model_train_config_overrides_the_recipe(tmp_path: Path) -> None:
    from train.nav.recipe import PRESETS
    from train.nav.train_settings import NavTrainSettings

    cfg = tmp_path / "recipe.toml"
    cfg.write_text('preset = "short"\nepochs = 3\nlabel_near_m = 5.0\nresume = true\n')
    s = build(NavTrainSettings, _ns("model", "train", "--config", str(cfg), "--epochs", "2"))
    assert (s.preset, s.epochs, s.resume, s.training_seed) == ("short", 2, True, 0)
    recipe = s.recipe()
    assert recipe.first.epochs == 2 and recipe.labels.lookahead_m == 5.0
    assert recipe.finetune == PRESETS["short"].finetune  # --epochs is round 0's
    cfg.write_text("teacher_weight = 0.5\n")
    with pytest.raises(ConfigError, match="needs at least one --teacher"):
        build(NavTrainSettings, _ns("model", "train", "--config", str(cfg))).recipe()


def test_a_scheduler_config_sets_the_command_and_its_simulated_hardware(tmp_path: Path) -> None:
    from train.scheduler.settings import PolicyEvalSettings, SimSettings

    cfg = tmp_path / "eval.toml"
    cfg.write_text('edge_cores = 2.0\npolicy = ["a3d", "local"]\nrtt_s = 0.1\n')
    ns = _ns("scheduler", "eval", "--config", str(cfg), "--deadline-s", "0.5")
    ev, hw = build(PolicyEvalSettings, ns), build(SimSettings, ns)
    assert (ev.edge_cores, ev.policies) == (2.0, ("a3d", "local"))
    assert (hw.rtt_s, hw.offload_deadline_s) == (0.1, 0.5)
    cfg.write_text("rtt = 0.1\n")
    with pytest.raises(ConfigError, match="did you mean rtt_s"):
        build(SimSettings, _ns("scheduler", "eval", "--config", str(cfg)))


def test_an_autopilot_config_and_its_defaults_from_the_mock(tmp_path: Path) -> None:
    from hil.autopilot.battery import BatteryConfig
    from hil.autopilot.settings import AutopilotSettings

    cfg = tmp_path / "mock.toml"
    cfg.write_text('instance = 2\nwind_north_m_s = 2.0\nparam = ["MPC_XY_VEL_MAX=5"]\n')
    s = build(AutopilotSettings, _ns("hil", "autopilot", "--config", str(cfg)))
    assert (s.instance, s.wind_north_m_s, s.param) == (2, 2.0, ("MPC_XY_VEL_MAX=5",))
    assert s.battery_endurance_s == BatteryConfig().hover_endurance_s  # declared once
    ap = s.config()
    assert ap.sys_id == 3 and ap.control_endpoint == "tcp://127.0.0.1:5711"
    assert [(ln.name, ln.remote_port) for ln in ap.links] == [("offboard", 14542), ("gcs", 14550)]


def test_numbers_set_in_code_obey_the_option_rules() -> None:
    with pytest.raises(ConfigError, match="--edge-cores"):
        FlightSpec(edge_cores=float("inf"))
    with pytest.raises(ConfigError, match="--time-limit-s"):
        FlightSpec(time_limit_s=-5.0)
    with pytest.raises(ConfigError, match="--tau-s"):
        OnboardConfig(tau_s=0.0)
    with pytest.raises(ConfigError, match="--idle-timeout-s"):
        EdgeServerConfig(insecure=True, idle_timeout_s=-1).validate()
