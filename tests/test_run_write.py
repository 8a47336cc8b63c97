"""Writing a tracking run's folder: the bag and the figures are made by two processes
(experiments/run.py ``_bag_beside_figures``), every figure once, and a failure in
either leaves no folder behind."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("rosbags")

from flatfloor.experiments import resolve_config, run_experiment  # noqa: E402
from flatfloor.io.runfolder import MANIFEST, read_run  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.viz.figures import run_figure_names  # noqa: E402


def _config() -> dict:
    return resolve_config({"waypoints": circle().to_dict()["waypoints"][:3], "scenario": "arc", "seed": 2})


@pytest.fixture(scope="module")
def plan_and_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("write") / "run"
    result = run_experiment(_config(), out)
    return result.plan, out


def test_bag_and_every_figure_are_written_once_and_listed_in_the_manifest(plan_and_run):
    _, out = plan_and_run
    run = read_run(out)
    names = run_figure_names(run)
    assert "plan.png" in names and "actuation.png" in names
    assert sorted(p.name for p in run.figures_dir.iterdir()) == sorted(names)
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert {f"figures/{n}" for n in names} | {"bag/bag.mcap", "bag/metadata.yaml"} <= set(files)
    assert all(size > 0 for size in files.values())


@pytest.mark.parametrize("broken", ["flatfloor.ros.bag.write_run_bag", "flatfloor.viz.figures.actuation_figure"])
def test_a_failing_bag_or_figure_leaves_no_folder(plan_and_run, tmp_path, monkeypatch, broken):
    plan, _ = plan_and_run
    module, _, name = broken.rpartition(".")

    def fail(*args, **kwargs):
        raise OSError("disk full (test)")

    monkeypatch.setattr(f"{module}.{name}", fail)
    out = tmp_path / "run"
    with pytest.raises((RuntimeError, OSError), match="disk full"):
        run_experiment(_config(), out, plan=plan)
    assert list(tmp_path.iterdir()) == []  # neither the folder nor its staging sibling


def test_without_a_bag_the_figures_are_still_all_drawn(plan_and_run, tmp_path):
    plan, _ = plan_and_run
    out = tmp_path / "nobag"
    run_experiment({**_config(), "bag": {"enabled": False}}, out, plan=plan)
    run = read_run(out)
    assert not (out / "bag").exists()
    assert sorted(p.name for p in run.figures_dir.iterdir()) == sorted(run_figure_names(run))
