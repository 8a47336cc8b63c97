"""Sweeps: grid expansion and refusals, in-process and cluster runs, summaries, commands."""

from __future__ import annotations

import json

import pytest
import yaml

from flatfloor import ConfigError
from flatfloor.cli import main
from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.sweep import TIMING_KEYS, expand_grid, summarize, sweep

SHORT = {
    "scenario": "short",
    "waypoints": [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 10.0, "x": 0.7, "y": 1.5}],
}


def _base(**overrides):
    return resolve_config(dict(SHORT), overrides={"floor": "flat", **overrides})


def test_grid_expands_to_the_cartesian_product_first_key_outermost():
    points = expand_grid({"controller.rate_hz": [25, 50], "modulator.threshold": [0.7, 0.8, 0.9]},
                         floors=["flat", "default"])
    assert len(points) == 12
    assert points[0] == {"controller.rate_hz": 25, "modulator.threshold": 0.7, "floor": "flat"}
    assert points[1] == {"controller.rate_hz": 25, "modulator.threshold": 0.7, "floor": "default"}
    assert points[-1] == {"controller.rate_hz": 50, "modulator.threshold": 0.9, "floor": "default"}
    # list values (weight vectors) are single values of their key
    q = [[1.0] * 7, [2.0] * 7]
    assert [p["controller.Q"] for p in expand_grid({"controller.Q": q})] == q
    assert expand_grid({}) == [{}]
    # linked keys vary together: one axis
    linked = expand_grid({"modulator.threshold, modulator.torque_weight": [[0.7, 0.5], [0.8, 1.0]],
                          "controller.rate_hz": [25, 50]})
    assert linked == [
        {"modulator.threshold": 0.7, "modulator.torque_weight": 0.5, "controller.rate_hz": 25},
        {"modulator.threshold": 0.7, "modulator.torque_weight": 0.5, "controller.rate_hz": 50},
        {"modulator.threshold": 0.8, "modulator.torque_weight": 1.0, "controller.rate_hz": 25},
        {"modulator.threshold": 0.8, "modulator.torque_weight": 1.0, "controller.rate_hz": 50},
    ]


@pytest.mark.parametrize(
    "grid, kwargs, message",
    [
        ({"contoller.Q": [[1] * 7]}, {}, r"grid key 'contoller.Q': unknown config key 'contoller'"),
        ({"seed": [0, 1]}, {}, r"grid key 'seed'.*--seeds 0,1,2"),
        ({"preset": ["paper"]}, {}, r"grid key 'preset'.*one sweep per preset"),
        ({"floor.name": ["flat"]}, {}, r"grid key 'floor.name'.*use the key 'floor'"),
        ({"controller.rate_hz.x": [1]}, {}, r"grid key 'controller.rate_hz.x': 'controller.rate_hz' is .* not a mapping"),
        ({"modulator.threshold": 0.7}, {}, r"grid 'modulator.threshold': expected a list.*threshold=\[a,b\]"),
        ({"modulator.threshold": []}, {}, r"grid 'modulator.threshold': no values"),
        ({"modulator.threshold": [0.7, 0.7]}, {}, r"value 0.7 is listed twice"),
        ({"controller": [{"rate_hz": 25}], "controller.Q": [[1] * 7]}, {}, r"'controller' and 'controller.Q' overlap"),
        ({"floor": ["flat"]}, {"floors": ["default"]}, r"floors: .* not both"),
        ({"modulator.threshold,modulator.torque_weight": [[0.7, 0.5], [0.8]]}, {},
         r"linked keys take one value per key \(2 in a list\), got \[0.8\]"),
        ({"modulator.threshold": [0.7], "modulator.threshold,floor": [[0.8, "flat"]]}, {},
         r"grid key 'modulator.threshold' is given twice"),
        ({"modulator.threshold,modulator.torque_weight": [[0.7, 0.5], [0.8, -2]]}, {},
         r"grid 'modulator.threshold,modulator.torque_weight' = \[0.8,-2\]: .*torque_weight"),
        ({"floor": [3]}, {}, r"grid 'floor': floors are named by strings"),
        ({"modulator.thresh": [0.7]}, {}, r"grid 'modulator.thresh' = 0.7: modulator: unknown option\(s\) \['thresh'\]"),
        ({"modulator.threshold": [0.8, -1]}, {}, r"grid 'modulator.threshold' = -1: .*must be in \[0.5, 1\]"),
        ({"modulator.threshold": ["high"]}, {}, r"grid 'modulator.threshold' = \"high\": modulator.threshold: must be a number, got 'high'"),
        ({"controller.rate_hz": [33]}, {}, r"grid 'controller.rate_hz' = 33: .*controller"),
        ({"floor": ["nowhere.png"]}, {}, r"grid 'floor' = \"nowhere.png\""),
        ({}, {"seeds": []}, r"seeds: expected a non-empty list"),
        ({}, {"seeds": [0, -1]}, r"seeds: -1 is not a non-negative integer"),
        ({}, {"seeds": [1, 1]}, r"lists a seed twice"),
        ({}, {"workers": -1}, r"workers must be a non-negative integer"),
    ],
)
def test_bad_grids_seeds_and_workers_are_refused_before_running(grid, kwargs, message):
    kwargs = {"seeds": [0], "workers": 0, **kwargs}
    with pytest.raises(ConfigError, match=message):
        sweep(_base(), grid, **kwargs)


def _strip(metrics):
    return {k: v for k, v in metrics.items() if k not in TIMING_KEYS}


def test_in_process_sweep_applies_each_point_and_seed():
    calls = []
    rows = sweep(_base(), {"modulator.threshold": [0.7, 0.8]}, [0, 1], workers=0,
                 progress=lambda done, total, row: calls.append((done, total, row["seed"])))
    assert [(r["modulator.threshold"], r["seed"]) for r in rows] == [(0.7, 0), (0.7, 1), (0.8, 0), (0.8, 1)]
    assert [c[:2] for c in calls] == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert not set(TIMING_KEYS) & set(rows[0])
    # a row is the run of that point, bit for bit
    config = _base(seed=1, modulator={"threshold": 0.7})
    direct = _strip(run_experiment(config, None, figures=False).metrics)
    assert {k: rows[1][k] for k in direct} == direct
    assert rows[0]["e_xy"] != rows[1]["e_xy"] and rows[1]["e_xy"] != rows[3]["e_xy"]


def test_a_two_worker_cluster_gives_the_in_process_rows():
    grid = {"modulator.threshold": [0.7, 0.8]}
    local = sweep(_base(), grid, [0, 1], floors=["flat", "default"], workers=1)
    cluster = sweep(_base(), grid, [0, 1], floors=["flat", "default"], workers=2)
    assert len(cluster) == 8
    assert cluster == local
    assert [r["floor"] for r in cluster[:4]] == ["flat", "flat", "default", "default"]


def test_summarize_gives_statistics_over_seeds_per_group():
    rows = [{"q": q, "floor": "flat", "seed": s, "e_xy": e, "e_theta_deg": 2 * e, "firings_per_s": 1.0}
            for q, values in (([1, 2], (1.0, 3.0, 8.0)), ([3, 4], (2.0, 4.0, 4.0))) for s, e in enumerate(values)]
    summary = summarize(rows, by=["q", "floor"])
    assert [s["q"] for s in summary] == [[1, 2], [3, 4]]
    first = summary[0]
    assert first["n"] == 3 and first["seeds"] == [0, 1, 2] and first["floor"] == "flat"
    assert first["e_xy"] == {"median": 3.0, "mean": 4.0, "min": 1.0, "max": 8.0}
    assert first["e_theta_deg"]["median"] == 6.0
    assert summary[1]["e_xy"] == {"median": 4.0, "mean": 10.0 / 3.0, "min": 2.0, "max": 4.0}
    (everything,) = summarize(rows, by=[])
    assert everything["n"] == 6 and everything["e_xy"]["median"] == 3.5
    (only,) = summarize(rows[:2], by=["q"], metrics=["firings_per_s"])
    assert only["firings_per_s"]["max"] == 1.0 and "e_xy" not in only
    with pytest.raises(ConfigError, match=r"row 0 has no key\(s\) \['gain'\]"):
        summarize(rows, by=["gain"])


def test_sweep_command_prints_medians_and_writes_rows_and_summary(tmp_path, capsys):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump({**SHORT, "floor": "flat"}))
    out = tmp_path / "sweep"
    code = main(["sweep", str(scenario), "--grid", "modulator.threshold=[0.7,0.8]", "--seeds", "0",
                 "--workers", "0", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[1].split()[:3] == ["modulator.threshold", "floor", "seeds"]
    assert lines[2].split()[:3] == ["0.7", "flat", "1"] and lines[3].split()[0] == "0.8"
    record = json.loads((out / "sweep.json").read_text())
    assert record["grid"] == {"modulator.threshold": [0.7, 0.8]} and record["seeds"] == [0]
    assert [r["modulator.threshold"] for r in record["rows"]] == [0.7, 0.8]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["by"] == ["modulator.threshold", "floor"]
    assert summary["rows"][0]["e_xy"]["median"] == record["rows"][0]["e_xy"]
    assert f"{record['rows'][0]['e_xy'] * 1000:.3f}" in lines[2]
    # linked keys: one column per config path
    assert main(["sweep", str(scenario), "--grid", "modulator.threshold,modulator.torque_weight=[[0.7,0.5]]",
                 "--workers", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:3] == ["modulator.threshold", "modulator.torque_weight", "floor"]
    assert lines[2].split()[:3] == ["0.7", "0.5", "flat"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--grid", "modulator.threshold=0.7"], r"--grid modulator.threshold: expected a YAML list.*=\[0.7\]"),
        (["--grid", "modulator.threshold"], r"expected KEY=YAMLLIST"),
        (["--grid", "a.b=[1]", "--grid", "a.b=[2]"], r"--grid a.b: given twice"),
        (["--seeds", "0,x"], r"--seeds '0,x': expected comma-separated"),
        (["--seeds", "0,0"], r"listed twice"),
        (["--grid", "contoller.Q=[[1]]"], r"unknown config key 'contoller'"),
    ],
)
def test_sweep_command_refuses_bad_arguments(args, message, capsys):
    assert main(["sweep", "circle", "--workers", "0", *args]) == 2
    import re

    assert re.search(message, capsys.readouterr().err)


def test_reproduce_with_seeds_prints_medians_and_writes_table2_seeds(tmp_path, capsys):
    code = main(["reproduce", "--seeds", "0,1", "--presets", "default", "--cases", "line_map", "--workers", "0",
                 "--out", str(tmp_path)])
    assert code == 0
    text = capsys.readouterr().out
    assert "medians over seeds 0,1" in text and "line_map" in text
    record = json.loads((tmp_path / "table2_seeds.json").read_text())
    assert record["seeds"] == [0, 1]
    runs = record["runs"]["default"]["line_map"]
    assert sorted(runs) == ["0", "1"]
    median = record["median"]["default"]["line_map"]["e_xy"]
    assert median == pytest.approx((runs["0"]["e_xy"] + runs["1"]["e_xy"]) / 2)
    assert not (tmp_path / "table2.json").exists() and not (tmp_path / "default").exists()
    assert main(["reproduce", "--seed", "1", "--seeds", "0,1", "--out", str(tmp_path)]) == 2
    assert "give one of them" in capsys.readouterr().err
