"""Whole runs: config resolution, determinism, run folders, the reproduce table."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor import ConfigError
from flatfloor.cli import main
from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.reproduce import format_table
from flatfloor.io.runfolder import read_run

SHORT = {
    "scenario": "short-line",
    "waypoints": [
        {"t": 0.0, "x": 0.5, "y": 1.5},
        {"t": 8.0, "x": 0.7, "y": 1.6},
        {"t": 16.0, "x": 0.9, "y": 1.5},
    ],
}


def _short(preset="default", **overrides):
    return resolve_config(dict(SHORT), preset=preset, overrides=overrides)


def test_presets_and_overrides_merge_in_order():
    config = _short("paper", floor="flat", seed=4)
    assert config["preset"] == "paper"
    assert config["controller"]["rate_hz"] == 10 and config["controller"]["clip"] is True
    assert config["floor"] == "flat" and config["seed"] == 4
    assert config["planner"]["knots_per_segment"] == 21
    default = _short()
    # The resolved config is complete: each section holds every option of its class.
    assert default["allocator"]["name"] == "auto" and "speed_margin" in default["allocator"]
    assert default["plant"]["dt"] == 0.001 and default["sensors"]["rate_hz"] == 100.0
    # A component section naming another class replaces the preset's options.
    changed = resolve_config(dict(SHORT), overrides={"observer": {"name": "raw"}})
    assert changed["observer"] == {"name": "raw"}


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"flor": "flat"}, r"unknown key\(s\) \['flor'\]"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"controller": 3}, "'controller' must be a mapping"),
        ({"preset": "fast"}, "not a shipped preset"),
    ],
)
def test_bad_run_configs_are_refused_by_field(overrides, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config(dict(SHORT), overrides=overrides)


def test_a_run_is_deterministic_and_tracks_the_plan():
    a = run_experiment(_short(seed=1), None, figures=False)
    b = run_experiment(_short(seed=1), None, figures=False)
    c = run_experiment(_short(seed=2), None, figures=False)
    for key in ("e_x", "e_y", "e_theta_deg", "openings", "impulse_Ns"):
        assert a.metrics[key] == b.metrics[key]
    np.testing.assert_array_equal(a.loop.series["x_true"], b.loop.series["x_true"])
    assert a.metrics["e_x"] != c.metrics["e_x"]
    # The default tracker holds the short line to a few millimetres with few firings.
    assert a.metrics["e_xy"] < 0.01
    assert a.metrics["valve_violations"] == 0
    assert a.metrics["duration_s"] == pytest.approx(16.0)


def test_paper_preset_tracks_loosely_but_stably():
    m = run_experiment(_short("paper", floor="flat"), None, figures=False).metrics
    assert 0.002 < m["e_xy"] < 0.1
    assert m["valve_violations"] == 0


def test_run_command_writes_a_complete_run_folder(tmp_path, capsys):
    scenario = tmp_path / "short.yaml"
    import yaml

    scenario.write_text(yaml.safe_dump(SHORT))
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--out", str(out), "--floor", "flat", "--seed", "3",
                 "--set", "controller.rate_hz=25", "--set", "modulator.rate_hz=25"]) == 0
    printed = capsys.readouterr().out
    assert "e_xy" in printed and "run folder" in printed
    run = read_run(out)
    assert run.config["seed"] == 3 and run.config["controller"]["rate_hz"] == 25
    assert run.config["platform"]["mass"] == pytest.approx(221.67)
    for key in ("e_x", "e_y", "e_xy", "e_theta_deg", "firings_per_s", "impulse_Ns", "wheel_saturated_s",
                "plan_s", "wall_s", "seed"):
        assert key in run.metrics
    assert run.metrics["plan_s"] > 0
    n = len(run.series["t"])
    assert n == 1601 and run.series["x_ref"].shape == (n, 7) and run.series["valves"].shape == (n, 8)
    assert (out / "plan.json").is_file()
    assert len(list((out / "figures").glob("*.png"))) >= 4


def test_run_command_reports_bad_input(tmp_path, capsys):
    assert main(["run", "circle", "--out", str(tmp_path / "r"), "--set", "controller.gain=3"]) == 2
    assert "controller: unknown option(s) ['gain']" in capsys.readouterr().err
    assert main(["run", "circle", "--out", str(tmp_path / "r"), "--set", "novalue"]) == 2


def test_reproduce_table_lines_up_with_the_paper():
    m = {"e_x": 0.01, "e_y": 0.02, "e_xy": 0.025, "e_theta_deg": 1.5, "firings_per_s": 0.5}
    text = format_table({"paper": {"circle_flat": m}, "default": {"circle_flat": m}})
    lines = text.splitlines()
    assert lines[0].split() == ["circle_flat", "Table", "2", "paper", "default"]
    assert lines[3].split()[:3] == ["e_xy", "[cm]", "3.27"]  # the paper's 0.0327 m
    assert lines[3].split()[3:] == ["2.50", "2.50"]


def test_shipped_examples_resolve():
    from pathlib import Path

    import yaml

    from flatfloor.experiments.campaign import load_campaign
    from flatfloor.experiments.run import build_setup, make_plant

    for path in sorted(Path(__file__).parent.parent.joinpath("examples").glob("*.yaml")):
        if "seeds" in yaml.safe_load(path.read_text()):  # a campaign file (docs/campaigns.md)
            assert load_campaign(path).runs
            continue
        config = resolve_config(str(path))
        setup = build_setup(config)
        make_plant(setup, np.random.default_rng(0))  # plant options valid
        assert len(setup.waypoints) >= 2
