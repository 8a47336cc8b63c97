"""The typed run config: field-level errors, every rate resolved, validation without
building, YAML floats, binary files, plug-ins, and commands that honour the config."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from importlib import resources
from pathlib import Path

import pytest

from flatfloor.cli import main
from flatfloor.cli._config import parse_set
from flatfloor.core.errors import ConfigError, PluginError
from flatfloor.core.yamlio import load_yaml
from flatfloor.model.platform import Platform
from flatfloor.system.config import load_preset, resolve_config, validate_config
from flatfloor.system.registry import build_component, validate_section

SRC = Path(__file__).resolve().parent.parent / "src"
ESA = resources.files("flatfloor") / "data" / "platforms" / "esa_orgl.yaml"


def _heavy_platform(tmp_path: Path) -> Path:
    """The ESA platform at twice the mass, the mass written as an exponent float."""
    text = ESA.read_text()
    assert "mass: 221.67 " in text
    path = tmp_path / "heavy.yaml"
    path.write_text(text.replace("mass: 221.67 ", "mass: 4.4334e2 ", 1))
    return path


# --------------------------------------------------------------------------- field-level errors


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"floor": 3}, r"^floor: must be a string, got 3$"),
        ({"platform": "nowhere.yaml"}, r"platform file nowhere\.yaml: cannot be read"),
        ({"plant": {"dt": "fast"}}, r"plant\.dt: must be a number, got 'fast'"),
        ({"plant": {"dt": -1.0}}, r"plant\.dt must be a positive step"),
        ({"plant": {"backend": "gazebo"}}, r"plant\.backend: must be one of \['native', 'mujoco'\], got 'gazebo'"),
        ({"plant": {"step": 1}}, r"plant: unknown key\(s\) \['step'\]; allowed: \[.*'backend'.*'dt'"),
        ({"sensors": {"sigma_pos": 1}}, r"sensors: unknown key\(s\) \['sigma_pos'\]"),
        ({"sensors": {"rate_hz": 0}}, r"sensors\.rate_hz must be a positive number"),
        ({"sensors": {"rate_hz": 300}}, r"sensors\.rate_hz = 300 Hz does not divide the plant rate 1000 Hz"),
        ({"planner": {"knots_per_segment": "many"}}, r"planner\.knots_per_segment: must be an integer, got 'many'"),
        ({"planner": {"cost_quadrature": "simpson"}}, r"planner\.cost_quadrature: must be one of 'sum' or 'trapezoid'"),
        ({"planner": {"name": "rrt"}}, r"planner 'rrt' is unknown: use a built-in \['collocation'\]"),
        ({"controller": {"rate_hz": 0}}, r"controller\.rate_hz: must be > 0 .*, got 0"),
        ({"controller": {"rate_hz": 33}}, r"controller\.rate_hz = 33 Hz does not divide the plant rate"),
        ({"controller": {"R": 0}}, r"controller\.R: every weight must be > 0 .*got 0\.0"),
        ({"controller": {"R": [0.1, 1, 1, 1, -1, 1, 1, 1, 1]}}, r"controller\.R: every weight must be > 0"),
        ({"controller": {"R": 1.0}}, r"controller\.R is given without controller\.Q: give both"),
        ({"controller": {"Q": [1, 2]}}, r"controller\.Q: must list 7 non-negative weights"),
        ({"controller": {"gain": 3}}, r"controller: unknown option\(s\) \['gain'\]; allowed: \['Q', 'R', 'angle_tolerance', 'clip'"),
        ({"allocator": {"speed_margin": "most"}}, r"allocator\.speed_margin: must be a number, got 'most'"),
        ({"modulator": {"rate_hz": 0}}, r"modulator\.rate_hz: must be > 0"),
        ({"modulator": {"threshold": [0.8]}}, r"modulator\.threshold: must be a number, got \[0\.8\]"),
        ({"observer": {"use_velocity": "sometimes"}}, r"observer\.use_velocity: must be true or false"),
        ({"observer": {"name": "raw", "gain": 1}}, r"observer: unknown option\(s\) \['gain'\]; allowed: \[\]"),
    ],
)
def test_bad_fields_are_named_with_the_fix(overrides, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config("circle", overrides=overrides)


def test_every_bad_field_of_a_section_is_reported_at_once():
    with pytest.raises(ConfigError) as info:
        resolve_config("circle", overrides={"controller": {"rate_hz": "fast", "clip": "maybe", "Q": [1, "a"]}})
    text = str(info.value)
    for part in ("controller.rate_hz: must be a number, got 'fast'", "controller.clip: must be true or false",
                 "controller.Q.1: must be a number, got 'a'"):
        assert part in text


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_the_resolved_config_holds_every_block_rate(preset):
    config = resolve_config("circle", preset=preset)
    rates = {k: config[k]["rate_hz"] for k in ("sensors", "controller", "modulator")}
    assert config["plant"]["dt"] == 0.001
    assert rates == ({"sensors": 100.0, "controller": 50.0, "modulator": 50.0} if preset == "default"
                     else {"sensors": 100.0, "controller": 10.0, "modulator": 10.0})
    # Validation is idempotent: a resolved config (a run folder's) resolves to itself.
    assert validate_config(config) == config


def test_a_rate_left_out_comes_from_the_options_model():
    # The paper preset's sigma_delta gives a rate; a section without one takes the class default.
    config = resolve_config("circle", overrides={"modulator": {"name": "sigma_delta"}})
    assert config["modulator"]["rate_hz"] == 10.0  # SigmaDeltaConfig.rate_hz
    assert config["plant"]["dt"] == 0.001 and config["sensors"]["rate_hz"] == 100.0


def test_a_missing_tracker_section_is_named():
    config = resolve_config("circle")
    del config["observer"]
    with pytest.raises(ConfigError, match=r"observer: missing; name one in the preset or the config"):
        validate_config(config)


# --------------------------------------------------------------------------- YAML floats, binary files


def test_exponent_floats_are_floats_in_every_yaml_source(tmp_path):
    assert parse_set(["modulator.threshold=8e-1", "plant.dt=1e-3"]) == {"modulator": {"threshold": 0.8},
                                                                         "plant": {"dt": 0.001}}
    assert load_yaml("[1e-3, 8e-1, -2E+5, 10, x1e3]") == [0.001, 0.8, -200000.0, 10, "x1e3"]
    preset = tmp_path / "preset.yaml"
    preset.write_text(textwrap.dedent("""\
        controller: {name: tvlqr, rate_hz: 5e1, position_tolerance: 8e-2}
        modulator: {name: wrench_sigma_delta, rate_hz: 5e1, threshold: 8e-1}
        observer: {name: kalman, accel_noise: 2e-3}
    """))
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(f"scenario: circle\npreset: {preset}\nplant: {{dt: 1e-3}}\nsensors: {{sigma_position: 1e-3}}\n")
    config = resolve_config(str(scenario))
    assert config["controller"]["position_tolerance"] == 0.08
    assert config["modulator"]["threshold"] == 0.8 and config["observer"]["accel_noise"] == 0.002
    assert config["plant"]["dt"] == 0.001 and config["sensors"]["sigma_position"] == 0.001
    assert Platform.from_file(_heavy_platform(tmp_path)).mass == pytest.approx(443.34)


def test_binary_files_are_config_errors_naming_the_file(tmp_path):
    blob = tmp_path / "blob.yaml"
    blob.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00binary")
    with pytest.raises(ConfigError, match=rf"scenario file {blob}: not a text \(UTF-8\) YAML file"):
        resolve_config(str(blob))
    with pytest.raises(ConfigError, match=rf"preset file {blob}: not a text \(UTF-8\) YAML file"):
        load_preset(str(blob))
    with pytest.raises(ConfigError, match=rf"platform file {blob}: not a text \(UTF-8\) YAML file"):
        resolve_config("circle", overrides={"platform": str(blob)})
    assert main(["plan", "line", "--platform", str(blob), "-o", str(tmp_path / "p.json")]) == 2


# --------------------------------------------------------------------------- plug-ins

PLUGIN = '''
import numpy as np
from pydantic import BaseModel, Field

BUILT = []


class GainObserver:
    """Options from the signature: gain (float), window (int)."""

    def __init__(self, context, gain: float = 0.3, window: int = 5):
        BUILT.append(self)
        self.gain = gain

    def reset(self, measurement): ...
    def predict(self, dt, command): ...
    def update(self, measurement): ...


class FixedRateController:
    rate_hz = 25.0

    def __init__(self, context):
        pass

    def reset(self, trajectory): ...
    def command(self, t, estimate): ...


class ModelController:
    class Options(BaseModel):
        model_config = {"extra": "forbid"}
        rate_hz: float = 20.0
        k: float = Field(1.0, gt=0)

    def __init__(self, context, rate_hz=20.0, k=1.0):
        self.rate_hz = rate_hz

    def reset(self, trajectory): ...
    def command(self, t, estimate): ...


class NotAnObserver:
    def __init__(self, context):
        pass

    def reset(self, measurement): ...


class Exploding:
    def __init__(self, context):
        raise RuntimeError("boom: no licence server")
'''


@pytest.fixture()
def plugin(tmp_path, monkeypatch):
    (tmp_path / "ffplug.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "ffplug"


def test_plugin_options_come_from_the_signature_or_a_declared_model(plugin):
    assert validate_section("observer", {"name": "ffplug:GainObserver", "gain": 1}) == {
        "name": "ffplug:GainObserver", "gain": 1.0, "window": 5}
    with pytest.raises(ConfigError, match=r"observer 'ffplug:GainObserver': unknown option\(s\) \['gian'\]; "
                                          r"allowed: \['gain', 'window'\]"):
        validate_section("observer", {"name": "ffplug:GainObserver", "gian": 1})
    with pytest.raises(ConfigError, match=r"observer\.window: must be an integer, got 'five'"):
        validate_section("observer", {"name": "ffplug:GainObserver", "window": "five"})
    with pytest.raises(ConfigError, match=r"controller\.k: must be > 0, got -1"):
        validate_section("controller", {"name": "ffplug:ModelController", "k": -1})
    assert validate_section("controller", {"name": "ffplug:ModelController"})["rate_hz"] == 20.0
    # A rate fixed as a class attribute is the section's rate; another one is refused.
    assert validate_section("controller", {"name": "ffplug:FixedRateController"})["rate_hz"] == 25.0
    with pytest.raises(ConfigError, match=r"runs at its fixed 25 Hz, got 50"):
        validate_section("controller", {"name": "ffplug:FixedRateController", "rate_hz": 50})


def test_broken_plugins_are_plugin_errors_naming_what_failed(plugin):
    from flatfloor.system.checks import check_context

    ctx = check_context()
    with pytest.raises(PluginError, match=r"observer 'ffplug:NotAnObserver' lacks method\(s\) \['predict', 'update'\]"):
        build_component("observer", {"name": "ffplug:NotAnObserver"}, ctx)
    with pytest.raises(PluginError, match=r"observer 'ffplug:Exploding': its constructor raised RuntimeError: boom"):
        build_component("observer", {"name": "ffplug:Exploding"}, ctx)
    with pytest.raises(PluginError, match=r"module 'ffplug' has no 'Missing'"):
        validate_section("observer", {"name": "ffplug:Missing"})


def test_validation_builds_nothing(tmp_path):
    """Validating a whole config (with a bad plug-in option) compiles no numba kernel,
    builds no NLP and constructs no component; in a fresh interpreter."""
    (tmp_path / "ffplug.py").write_text(PLUGIN)
    script = textwrap.dedent("""
        import json, sys
        from flatfloor.core.errors import ConfigError
        from flatfloor.system.config import resolve_config
        good = resolve_config("circle", overrides={"observer": {"name": "ffplug:GainObserver", "gain": 2}})
        try:
            resolve_config("circle", overrides={"observer": {"name": "ffplug:GainObserver", "gain": "high"}})
            message = None
        except ConfigError as exc:
            message = str(exc)
        import numba.core.registry
        compiled = sorted(
            f"{name}.{attr}" for name, module in list(sys.modules.items()) if name.startswith("flatfloor")
            for attr, value in vars(module).items()
            if isinstance(value, numba.core.registry.CPUDispatcher) and value.signatures)
        print(json.dumps({"message": message, "gain": good["observer"]["gain"], "compiled": compiled,
                          "built": len(sys.modules["ffplug"].BUILT),
                          "loaded": [m for m in ("casadi", "mujoco", "flatfloor.sim.mujoco_plant", "scipy.linalg",
                                                 "flatfloor.planning.collocation") if m in sys.modules]}))
    """)
    env = {"PYTHONPATH": f"{SRC}:{tmp_path}", "PATH": "/usr/bin:/bin", "NUMBA_CACHE_DIR": str(tmp_path / "nc")}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["message"] == "observer.gain: must be a number, got 'high'"
    assert report["gain"] == 2.0
    assert report["compiled"] == [] and report["built"] == 0
    # The planner's module is imported for its signature; casadi (the NLP), MuJoCo and scipy.linalg
    # (the TVLQR's terminal cost: flatfloor run resolves its config before forking its worker) are not.
    assert report["loaded"] == ["flatfloor.planning.collocation"]


# --------------------------------------------------------------------------- commands honour the config


def _cost(printed: str) -> float:
    line = next(ln for ln in printed.splitlines() if "total cost" in ln)
    return float(line.rsplit(":", 1)[1])


def test_plan_uses_the_configs_planner_platform_and_floor(tmp_path, capsys):
    heavy = _heavy_platform(tmp_path)
    assert main(["plan", "line", "--knots", "11", "-o", str(tmp_path / "a.json"), "--floor", "flat"]) == 0
    nominal = capsys.readouterr().out
    assert "on platform 'default', floor 'flat'" in nominal
    assert main(["plan", "line", "--knots", "11", "-o", str(tmp_path / "b.json"), "--platform", str(heavy)]) == 0
    heavier = capsys.readouterr().out
    assert f"on platform '{heavy}'" in heavier
    # Same accelerations at twice the mass: twice the force, four times u'Ru.
    assert _cost(heavier) == pytest.approx(4 * _cost(nominal), rel=1e-3)
    assert main(["plan", "line", "--knots", "11", "-o", str(tmp_path / "c.json"), "--set", "planner.R=2e0"]) == 0
    assert _cost(capsys.readouterr().out) == pytest.approx(2 * _cost(nominal), rel=1e-3)
    assert main(["plan", "line", "-o", str(tmp_path / "d.json"), "--set", "planner.knots=3"]) == 2
    assert "planner: unknown option(s) ['knots']" in capsys.readouterr().err


def test_simulate_uses_the_configs_platform(tmp_path, capsys):
    def travelled(*extra: str) -> float:
        assert main(["simulate", "--out", str(tmp_path / "s"), "--duration", "5", "--floor", "flat", "--overwrite",
                     *extra]) == 0
        line = next(ln for ln in capsys.readouterr().out.splitlines() if "travelled" in ln)
        return float(line.split("travelled")[1].split()[0])

    nominal = travelled()
    # The same pushes move twice the mass half as far.
    assert travelled("--platform", str(_heavy_platform(tmp_path))) == pytest.approx(nominal / 2, rel=0.02)
    assert main(["simulate", "--out", str(tmp_path / "s"), "--set", "plant.dt=3e-3", "--duration", "1"]) == 2
    assert "does not divide the plant rate" in capsys.readouterr().err


def test_check_runs_against_the_given_platform(tmp_path, capsys):
    heavy = _heavy_platform(tmp_path)
    assert main(["check", "allocator", "pairs", "--platform", str(heavy)]) == 0
    assert f"conforms on platform '{heavy}'" in capsys.readouterr().out
    assert main(["check", "controller", "tvlqr", "--option", "R=0"]) == 2
    assert "controller.R: every weight must be > 0" in capsys.readouterr().err


def test_one_list_of_node_roles():
    from flatfloor.cli.node import ROLES as cli_roles
    from flatfloor.ros.roles import ROLES

    assert cli_roles is ROLES
    pytest.importorskip("cyclonedds")
    from flatfloor.ros.launch import DEFAULT_NODES
    from flatfloor.ros.nodes import NODE_CLASSES

    assert set(NODE_CLASSES) == set(ROLES) and DEFAULT_NODES == ROLES


def test_every_shipped_floor_is_accepted_by_name_and_an_unknown_one_is_refused_naming_them():
    from flatfloor.core.errors import ConfigError
    from flatfloor.experiments import resolve_config
    from flatfloor.model.floor import SHIPPED_FLOORS
    from flatfloor.system.config import validate_config

    for name in ("flat", *SHIPPED_FLOORS):
        assert resolve_config("circle", preset="default", overrides={"floor": name})["floor"] == name
    with pytest.raises(ConfigError, match=r"floor 'nosuch': not 'flat', 'default', 'paperlike' or an existing map"):
        validate_config({**resolve_config("circle", preset="default"), "floor": "nosuch"})
