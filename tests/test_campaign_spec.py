"""Campaign files: seeds, criteria, expansion into runs, and field-level refusals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from flatfloor import ConfigError
from flatfloor.experiments.campaign_criteria import parse_criterion, statistic
from flatfloor.experiments.campaign_spec import load_campaign, parse_campaign, parse_seeds

TINY = {"waypoints": [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 2.0, "x": 0.55, "y": 1.5},
                      {"t": 4.0, "x": 0.6, "y": 1.5}]}


@pytest.fixture
def scenario(tmp_path: Path) -> str:
    import yaml

    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return str(path)


def test_seeds_from_ranges_lists_and_integers():
    assert parse_seeds("0..4") == [0, 1, 2, 3, 4]
    assert parse_seeds(7) == [7]
    assert parse_seeds(["0..2", 10, "20 .. 21"]) == [0, 1, 2, 10, 20, 21]
    assert len(parse_seeds("0..199")) == 200


@pytest.mark.parametrize("value, message", [
    ("4..0", r"range '4..0' is empty .* 0..4"),
    ("0-4", r"'0-4' is neither a non-negative integer nor a range a..b"),
    ([1, "0..2"], r"seed\(s\) \[1\] listed twice"),
    ([-1], r"-1 is negative"),
    ([True], r"True is not a seed"),
    ([], r"no seeds"),
])
def test_bad_seeds_are_refused_with_the_fix(value, message):
    with pytest.raises(ConfigError, match=message):
        parse_seeds(value)


def test_criteria_parse_without_eval_and_statistics_match_numpy():
    c = parse_criterion("e_xy_p95 <= 0.02")
    assert (c.metric, c.stat, c.op, c.bound) == ("e_xy", "p95", "<=", 0.02)
    assert parse_criterion("firings_per_s_max<3").metric == "firings_per_s"
    assert parse_criterion("failures == 0").stat is None
    assert c.holds(0.02) and not c.holds(0.0200001) and not c.holds(math.nan)
    v = np.random.default_rng(0).normal(size=101)
    assert statistic(v, "p95") == pytest.approx(np.percentile(v, 95))
    assert statistic(v, "p50") == pytest.approx(np.median(v)) == statistic(v, "median")
    assert statistic(v, "max") == v.max() and statistic([1.0, math.nan], "mean") != statistic([1.0], "mean")
    for bad, message in [("__import__('os').system('x') <= 1", r"expected '<metric>_<statistic> <op> <number>'"),
                         ("e_xy <= 0.02", r"'e_xy' names no statistic; end it with _mean"),
                         ("e_xy_p95 <= 2cm", r"expected '<metric>_<statistic>"),
                         ("e_xy_p95 =< 1", r"op one of")]:
        with pytest.raises(ConfigError, match=message):
            parse_criterion(bad)


def test_a_campaign_expands_to_the_product_with_stable_distinct_ids(scenario):
    raw = {"scenarios": [scenario], "floors": ["flat", "default"], "grid": {"modulator.threshold": [0.7, 0.8]},
           "seeds": "0..2", "set": {"controller.rate_hz": 25}}
    camp = parse_campaign(raw)
    assert len(camp.runs) == 2 * 2 * 3 and len(camp.groups) == 4
    assert len({r.run_id for r in camp.runs}) == 12
    first = camp.runs[0]
    assert first.params == {"scenario": scenario, "preset": "default", "floor": "flat", "modulator.threshold": 0.7,
                            "faults": "scenario", "reality": "ideal", "reality_seed": 0, "seed": 0}
    assert first.config["controller"]["rate_hz"] == 25 and first.config["modulator"]["threshold"] == 0.7
    assert first.config["floor"] == "flat" and first.config["seed"] == 0
    assert [r.params["seed"] for r in camp.runs[:3]] == [0, 1, 2]  # seeds innermost
    assert [r.run_id for r in parse_campaign(raw).runs] == [r.run_id for r in camp.runs]  # stable
    changed = parse_campaign({**raw, "set": {"controller.rate_hz": 50}})
    assert not {r.run_id for r in changed.runs} & {r.run_id for r in camp.runs}  # the config is in the id


def test_the_reality_axis_draws_one_platform_per_reality_seed_into_each_run_config(scenario):
    raw = {"scenarios": [scenario], "floors": ["flat"], "seeds": "0..1",
           "reality": {"preset": "hardware", "seeds": "3..5"}}
    camp = parse_campaign(raw)
    assert len(camp.runs) == 3 * 2 and len(camp.groups) == 1  # statistics over drawn platforms and seeds
    assert camp.groups[0].endswith("reality=hardware")
    assert [(r.params["reality_seed"], r.params["seed"]) for r in camp.runs] == [
        (3, 0), (3, 1), (4, 0), (4, 1), (5, 0), (5, 1)]
    assert all(r.config["reality"]["preset"] == "hardware" for r in camp.runs)
    assert [r.config["reality"]["seed"] for r in camp.runs] == [3, 3, 4, 4, 5, 5]
    assert camp.runs[0].config["reality"]["com_offset_sigma"] > 0  # the preset's effects, resolved
    assert len({r.run_id for r in camp.runs}) == 6
    ideal = parse_campaign({**raw, "reality": {"preset": "ideal"}})
    assert not {r.run_id for r in ideal.runs} & {r.run_id for r in camp.runs}


def test_fault_cases_are_an_axis_each_its_own_group_in_the_run_config(scenario):
    raw = {"scenarios": [scenario], "floors": ["flat"], "seeds": "0..1",
           "faults": ["none", {"t": 2.0, "thruster": "T2", "mode": "stuck_closed"},
                      [{"t": 1.0, "thruster": "T0", "mode": "weak", "scale": 0.5},
                       {"t": 2.0, "thruster": "T5", "mode": "stuck_open"}]]}
    camp = parse_campaign(raw)
    assert len(camp.runs) == 3 * 2 and len(camp.groups) == 3
    assert [r.config["faults"] for r in camp.runs[::2]] == [
        [], [{"t": 2.0, "thruster": "T2", "mode": "stuck_closed"}],
        [{"t": 1.0, "thruster": "T0", "mode": "weak", "scale": 0.5}, {"t": 2.0, "thruster": "T5", "mode": "stuck_open"}]]
    assert [r.params["faults"] for r in camp.runs[::2]] == [
        "none", "T2 stuck_closed @2s", "T0 weak x0.5 @1s; T5 stuck_open @2s"]
    assert camp.groups[1].endswith("faults=T2 stuck_closed @2s")
    assert len({r.run_id for r in camp.runs}) == 6


def test_the_shipped_examples_are_40_run_campaigns():
    camp = load_campaign(Path(__file__).parents[1] / "examples" / "verify_default.yaml")
    assert len(camp.runs) == 40 and len(camp.groups) == 4 and len(camp.criteria) == 4
    hardware = load_campaign(Path(__file__).parents[1] / "examples" / "verify_hardware.yaml")
    assert len(hardware.runs) == 40 and len(hardware.groups) == 2 and len(hardware.criteria) == 5
    assert {r.params["reality_seed"] for r in hardware.runs} == set(range(20))


@pytest.mark.parametrize("change, message", [
    ({"sedes": 3}, r"unknown field\(s\) \['sedes'\]; allowed"),
    ({"seeds": None}, r"field 'seeds': None is neither"),
    ({"floors": "flat"}, None),
    ({"floors": []}, r"field 'floors': expected a non-empty list of names"),
    ({"presets": ["nope"]}, r"preset 'nope'.*not a shipped preset"),
    ({"scenarios": ["missing.yaml"]}, r"field 'scenarios': scenario file 'missing.yaml' not found"),
    ({"grid": {"modulator.threshold": [0.8, -1]}}, r"group .*modulator.threshold=-1: .*must be in \[0.5, 1\]"),
    ({"grid": {"contoller.Q": [[1] * 7]}}, r"field 'grid': grid key 'contoller.Q': unknown config key"),
    ({"grid": {"floor": ["flat"]}}, r"field 'grid': 'floor' is an axis of the campaign; list the floors in 'floors'"),
    ({"set": {"seed": 3}}, r"field 'set': 'seed' is an axis of the campaign; give it as 'seeds'"),
    ({"set": {"modulator.thresh": 0.7}}, r"modulator: unknown option\(s\) \['thresh'\]"),
    ({"reality": {"preset": "wobbly"}}, r"unknown reality preset 'wobbly'; give one of \['ideal', 'hardware'\]"),
    ({"reality": {"preset": "lab.yaml"}}, r"field 'reality.preset': reality file 'lab.yaml' not found"),
    ({"reality": 3}, r"field 'reality': expected a mapping \{preset: NAME, seeds: RANGE\}"),
    ({"reality": {"preset": "ideal", "seeds": "0..3"}}, r"'ideal' reality draws nothing, so 4 reality seeds"),
    ({"reality": {"preset": "ideal", "seed": 1}}, r"field 'reality': unknown key\(s\) \['seed'\]"),
    ({"faults": [{"t": 3.0, "thruster": 2, "mode": "stuck_closed"}]},
     r"field 'faults\[0\]': faults\[0\].thruster: must be a thruster's name, got 2"),
    ({"faults": [{"t": 3.0, "thruster": "T2"}]}, r"field 'faults\[0\]': faults\[0\]: missing \['mode'\]"),
    ({"faults": [{"t": -1, "thruster": "T2", "mode": "stuck_open"}]}, r"field 'faults\[0\]': faults\[0\].t: must be a time >= 0"),
    ({"faults": ["none", {"t": 1, "thruster": "T2", "mode": "melted"}]},
     r"field 'faults\[1\]': faults\[0\].mode: must be one of \['stuck_closed', 'stuck_open', 'weak'\]"),
    ({"faults": []}, r"field 'faults': expected a non-empty list of fault cases"),
    ({"faults": [{"t": 1, "thruster": "T9", "mode": "stuck_open"}]}, r"faults\[0\].thruster: .*T9"),
    ({"criteria": ["e_xy <= 1"]}, r"field 'criteria\[0\]': criterion 'e_xy <= 1'"),
    ({"criteria": ["e_yx_p95 <= 1"]}, r"field 'criteria\[0\]': .*unknown metric 'e_yx'"),
    ({"batch_size": 0}, r"field 'batch_size': expected a positive integer or 'auto'"),
    ({"diverged_e_xy": -1}, r"field 'diverged_e_xy': expected a distance > 0"),
])
def test_bad_campaign_files_are_refused_field_by_field_before_running(tmp_path, scenario, change, message):
    import yaml

    raw = {"scenarios": [Path(scenario).name], "floors": ["flat"], "seeds": [0], **change}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(raw))
    if message is None:  # a single name is accepted as a list of one
        assert len(load_campaign(path).runs) == 1
        return
    with pytest.raises(ConfigError, match=rf"campaign file {path}: .*{message}"):
        load_campaign(path)
