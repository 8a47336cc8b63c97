"""Writing a tracking run's folder: the bag and the figures are made by two processes
(experiments/outputs.py ``write_outputs``), every figure once, and a failure in
either leaves no folder behind; likewise with the output worker ``flatfloor run``
starts before planning."""

from __future__ import annotations

import json
import os
import subprocess
import sys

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


def _break(monkeypatch, target: str) -> None:
    """Make the function ``target`` (dotted path) raise a disk-full OSError."""
    def fail(*args, **kwargs):
        raise OSError("disk full (test)")

    monkeypatch.setattr(target, fail)


@pytest.mark.parametrize("broken", ["flatfloor.ros.bag.write_run_bag", "flatfloor.viz.figures.actuation_figure"])
def test_a_failing_bag_or_figure_leaves_no_folder(plan_and_run, tmp_path, monkeypatch, broken):
    plan, _ = plan_and_run
    _break(monkeypatch, broken)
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


# ----------------------------------------------------------------- the output worker
# (flatfloor run starts it before planning: experiments/outputs.py)

def test_an_output_worker_writes_the_same_folder_with_the_plan_figure_drawn_ahead(plan_and_run, tmp_path):
    plan, reference = plan_and_run
    from flatfloor.experiments.outputs import output_worker

    out = tmp_path / "run"
    with output_worker() as worker:
        assert worker is not None
        run_experiment(_config(), out, plan=plan, outputs=worker)
        pid = worker.pid
    run = read_run(out)
    assert sorted(p.name for p in run.figures_dir.iterdir()) == sorted(run_figure_names(run))
    ref = json.loads((reference / MANIFEST).read_text())["files"]
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert set(files) == set(ref)
    # the plan figure drawn from the plan's arrays before the folder existed is the one drawn from plan.json
    assert (out / "figures" / "plan.png").read_bytes() == (reference / "figures" / "plan.png").read_bytes()
    with pytest.raises(ProcessLookupError):  # the worker has ended (and been reaped)
        os.kill(pid, 0)


@pytest.mark.parametrize("broken", ["flatfloor.ros.bag.RunBag.finish", "flatfloor.ros.bag.RunBag.add_rows",
                                    "flatfloor.viz.figures.actuation_figure"])
def test_a_failure_in_the_output_worker_leaves_no_folder(plan_and_run, tmp_path, monkeypatch, broken):
    plan, _ = plan_and_run
    from flatfloor.experiments.outputs import output_worker

    _break(monkeypatch, broken)  # before the worker is forked: it has the broken one
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="disk full"):
        with output_worker() as worker:
            run_experiment(_config(), out, plan=plan, outputs=worker)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("imu", [False, True])
def test_the_output_worker_writes_the_bag_from_the_loop_rows_byte_for_byte_the_folder_bag(plan_and_run, tmp_path,
                                                                                          monkeypatch, imu):
    """The worker's bag is the one streamed from the loop's rows (write_run_bag broken
    before the fork: never called) and is the bag write_run_bag makes of the folder
    (with the IMU's channels too)."""
    import filecmp
    import shutil

    plan, _ = plan_and_run
    from flatfloor.experiments.outputs import output_worker
    from flatfloor.ros.bag import write_run_bag

    config = {**_config(), "bag": {"epoch": 1_700_000_000_000_000_000}}
    if imu:
        config = resolve_config({**config, "sensors": {"imu": {"enabled": True}}})
    _break(monkeypatch, "flatfloor.ros.bag.write_run_bag")
    out = tmp_path / "run"
    with output_worker(figures=False) as worker:
        run_experiment(config, out, plan=plan, outputs=worker, figures=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # the scratch folder is gone
    assert ("imu_gyro" in read_run(out).series) is imu
    monkeypatch.undo()
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    write_run_bag(copy)
    for name in ("bag.mcap", "metadata.yaml"):
        assert filecmp.cmp(out / "bag" / name, copy / "bag" / name, shallow=False)


def _staged_copy(reference, folder, *, without: str):
    """A copy of the run folder ``reference`` as it is while being staged (no manifest)
    and before its outputs ``without`` (``bag`` or ``figures``) are made."""
    import shutil

    shutil.copytree(reference, folder)
    (folder / MANIFEST).unlink()
    shutil.rmtree(folder / without)
    return folder


def test_a_streamed_bag_of_other_rows_is_dropped(plan_and_run, tmp_path):
    """A bag streamed from rows that are not the folder's is not moved into it."""

    from flatfloor.experiments.streamed_bag import StreamedBag
    from flatfloor.io.runfolder import staged_elsewhere
    from flatfloor.planning.protocol import Plan

    _, reference = plan_and_run
    folder = _staged_copy(reference, tmp_path / "staged", without="bag")
    run = read_run(reference)
    rows = {k: v.copy() for k, v in run.series.items() if k != "x_ref"}
    trajectory = Plan.load(run.plan_path).trajectory
    started = run.metrics["started_unix_ns"]
    with staged_elsewhere(folder):
        for change in ("y_meas", "config", None):
            scratch = tmp_path / f"scratch-{change}"
            scratch.mkdir()
            block = {k: v.copy() for k, v in rows.items()}
            if change == "y_meas":
                block["y_meas"][7, 0] += 1e-12
            config = {**run.config, "scenario": "other"} if change == "config" else run.config
            stream = StreamedBag(scratch, config, trajectory, started)
            stream.add({k: v[:10] for k, v in block.items()})
            stream.add({k: v[10:] for k, v in block.items()})
            assert stream.finish_into(folder) is (change is None)
            assert (folder / "bag").is_dir() is (change is None)
            assert list(scratch.iterdir()) == []


def test_an_early_plan_figure_of_another_plan_is_drawn_again(plan_and_run, tmp_path):

    from flatfloor.experiments.outputs import write_outputs
    from flatfloor.io.runfolder import staged_elsewhere
    from flatfloor.viz.figures import plan_inputs

    _, reference = plan_and_run
    folder = _staged_copy(reference, tmp_path / "staged", without="figures")
    t, x, u, wp = plan_inputs(folder / "plan.json", read_run(reference).config.get("waypoints"))
    with staged_elsewhere(folder):
        write_outputs(folder, None, True, early_plan=((t, x + 1e-9, u, wp), b"not this one"))
        assert (folder / "figures" / "plan.png").read_bytes() == (reference / "figures" / "plan.png").read_bytes()
        write_outputs(folder, None, True, early_plan=((t, x, u, wp), b"drawn ahead"))
        assert (folder / "figures" / "plan.png").read_bytes() == b"drawn ahead"


def test_an_idle_output_worker_ends_with_its_block_and_the_command_never_imports_matplotlib(tmp_path):
    from flatfloor.experiments.outputs import output_worker

    with output_worker(bag=False) as worker:
        pid = worker.pid
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    with output_worker(bag=False, figures=False) as worker:
        assert worker is None  # nothing to prepare for: the caller writes in its own process
    code = ("import sys; from flatfloor.cli import main; "
            f"code = main(['run', 'circle', '--out', {str(tmp_path / 'run')!r}, '--set', 'controller.rate_hz=10', "
            "'--no-bag']); "
            "sys.exit(10 + code if any(m.split('.')[0] in ('matplotlib', 'rosbags') for m in sys.modules) else code)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "run" / "figures" / "actuation.png").is_file()


def test_an_output_worker_that_fails_before_the_run_is_done_leaves_no_folder(plan_and_run, tmp_path, monkeypatch):
    plan, _ = plan_and_run
    from flatfloor.experiments import outputs

    def broken(bag, figures):
        raise ImportError("no matplotlib (test)")

    monkeypatch.setattr(outputs, "_prepare", broken)
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="no matplotlib"):
        with outputs.output_worker() as worker:
            run_experiment(_config(), out, plan=plan, outputs=worker)
    assert list(tmp_path.iterdir()) == []


def test_the_output_worker_plans_the_same_plan_and_a_failed_plan_is_left_to_the_command(plan_and_run, tmp_path,
                                                                                          monkeypatch):
    import numpy as np

    from flatfloor.experiments import outputs, setup

    plan, _ = plan_and_run
    seen = []
    with outputs.output_worker(plan=_config()) as worker:
        got, plan_s = worker.take_plan(lambda i, n, _result: seen.append((i, n)))
        assert plan_s > 0
        for key in ("t", "x", "u", "xdot"):
            assert np.array_equal(getattr(got.trajectory, key), getattr(plan.trajectory, key))
        assert got.total_cost == plan.total_cost and seen == [(i, got.n_segments) for i in range(got.n_segments)]
        out = tmp_path / "run"
        run_experiment(_config(), out, plan=got, plan_s=plan_s, outputs=worker)  # its plan figure drawn there
    assert sorted(p.name for p in read_run(out).figures_dir.iterdir()) == sorted(run_figure_names(read_run(out)))

    def fail(*args, **kwargs):
        raise OSError("no solver (test)")

    monkeypatch.setattr(setup, "plan_waypoints", fail)
    with outputs.output_worker(plan=_config()) as worker:
        assert worker.take_plan() is None  # the command plans itself, and raises what it raises
        out = tmp_path / "second"
        run_experiment(_config(), out, plan=plan, outputs=worker)
    assert (out / "figures" / "plan.png").is_file()


def test_a_worker_whose_plan_is_not_taken_still_writes_the_folder(plan_and_run, tmp_path):
    from flatfloor.experiments.outputs import output_worker

    plan, _ = plan_and_run
    out = tmp_path / "run"
    with output_worker(plan=_config()) as worker:
        run_experiment(_config(), out, plan=plan, outputs=worker)
    assert (out / "bag" / "bag.mcap").is_file() and (out / "figures" / "plan.png").is_file()
