"""Results you can trust: a run that went wrong says so (status, exit code, partial
data kept), limits are refused before the work, edge inputs get clean errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from flatfloor.cli import RUN_STATUS_EXIT, exit_for_status, main
from flatfloor.control import tvlqr
from flatfloor.core.errors import ConfigError
from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments import run as run_module
from flatfloor.io.runfolder import read_run
from flatfloor.planning.waypoints import circle
from flatfloor.system.guards import GuardConfig
from flatfloor.system.metrics import tracking_errors

ABSURD_TRACKER = ["--set", "controller.Q=[1e-12,1e-12,1e-12,1e-12,1e-12,1e-12,1e-12]", "--set", "controller.R=1e6",
                  "--set", "controller.feedforward=false", "--set", "reality.floor_scale=300"]
"""A tracker with negligible gains and no feedforward on a floor pushing 300x harder:
it drifts off the plan within 2 s."""


def _state(t: float, x: float, y: float = 0.0) -> dict:
    return {"t": t, "x": x, "y": y, "theta": 0.0, "xdot": 0.0, "ydot": 0.0, "thetadot": 0.0, "omega_rw": 0.0}


def _arc(n: int = 3) -> dict:
    return {"waypoints": circle().to_dict()["waypoints"][:n], "scenario": "arc"}


def _scenario_file(tmp_path, data: dict, name: str = "scenario.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_a_diverging_run_stops_early_keeps_its_data_and_exits_non_zero(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", _scenario_file(tmp_path, _arc()), "--out", str(out), "--no-figures", "--no-bag",
                 *ABSURD_TRACKER])
    assert code == RUN_STATUS_EXIT["diverged"] == 3
    err = capsys.readouterr().err
    assert "run diverged: position error" in err and "guards.max_position_error_m = 0.25 m" in err
    assert f"the partial run is in {out}" in err
    run = read_run(out)
    m = run.metrics
    assert m["status"] == "diverged" and m["status_reason"].startswith("position error")
    assert m["e_xy_max"] > 0.25  # the sample that tripped the guard is kept
    assert m["duration_s"] < 5.0  # stopped early (the plan lasts 10 s)
    assert len(run.series["t"]) == round(m["duration_s"] * 100) + 1
    assert np.hypot(*(run.series["x_true"][-1, :2] - run.series["x_ref"][-1, :2])) > 0.25


def test_tight_guards_trip_and_loose_ones_do_not():
    config = resolve_config(_arc(2), overrides={"guards": {"max_position_error_m": 1e-4}})
    m = run_experiment(config, None).metrics
    assert m["status"] == "diverged" and "exceeds guards.max_position_error_m = 0.0001 m" in m["status_reason"]
    m = run_experiment(resolve_config(_arc(2)), None).metrics
    assert m["status"] == "ok" and m["status_reason"] is None and m["duration_s"] == pytest.approx(5.0)


def test_air_bearings_leaving_the_map_save_the_partial_run_as_diverged(tmp_path):
    # The planner is allowed past the map's edge (x = 5.12 m); the bearings (0.25 m out) cross it at x ~ 4.87 m.
    config = resolve_config({"waypoints": [_state(0.0, 4.0), _state(30.0, 5.5)], "scenario": "off-map",
                             "planner": {"floor_area": [-6, 6, -6, 6]}, "guards": {"on_floor": False}})
    result = run_experiment(config, tmp_path / "run", figures=False)
    m = read_run(tmp_path / "run").metrics
    assert m == json.loads(json.dumps(result.metrics))
    assert m["status"] == "diverged"
    assert "an air bearing left the floor map default between t = " in m["status_reason"]
    assert "keep the plan on the map or use a larger map" in m["status_reason"]
    x_last = result.loop.series["x_true"][-1, 0]
    assert 4.6 < x_last < 5.12 - 0.2 and 0 < m["duration_s"] < 30.0


def test_the_on_floor_guard_stops_a_run_leaving_the_floor_area():
    config = resolve_config({"waypoints": [_state(0.0, 2.0), _state(20.0, 2.8)], "scenario": "edge",
                             "planner": {"floor_area": [-6, 6, -6, 6]}})
    m = run_experiment(config, None).metrics
    assert m["status"] == "diverged"
    assert "left the floor area x [-2.4, 2.4] m" in m["status_reason"] and "(guards.on_floor)" in m["status_reason"]


def test_ctrl_c_during_tracking_saves_the_run_as_interrupted(tmp_path):
    def progress(done, total):
        if done >= 2.0:
            raise KeyboardInterrupt

    result = run_experiment(resolve_config(_arc(2)), tmp_path / "run", progress=progress, figures=False)
    m = read_run(tmp_path / "run").metrics
    assert m["status"] == "interrupted" and m["status_reason"].startswith("interrupted (Ctrl-C) at t = 2.0")
    assert 2.0 <= m["duration_s"] < 2.1 and len(result.loop.series["t"]) == round(m["duration_s"] * 100) + 1
    assert exit_for_status("run", m) == 130


def test_every_status_but_ok_gives_a_non_zero_exit_with_a_message(capsys):
    assert exit_for_status("run", {"status": "ok"}) == 0
    assert capsys.readouterr().err == ""
    codes = {s: exit_for_status("run", {"status": s, "status_reason": f"why {s}"}, "DIR")
             for s in ("diverged", "failsafe", "interrupted")}
    assert codes == {"diverged": 3, "failsafe": 4, "interrupted": 130}
    assert "flatfloor run: run failsafe: why failsafe; the partial run is in DIR" in capsys.readouterr().err


def test_heading_errors_are_unwrapped_and_revolutions_reported():
    t = np.linspace(0.0, 10.0, 1001)
    ref = np.zeros((t.size, 7))
    spun = ref.copy()
    spun[:, 2] = np.linspace(0.0, 8 * 2 * math.pi, t.size)  # the platform spun 8 times, the plan did not turn
    m = tracking_errors(t, spun, ref, 0.0, 10.0)
    assert m["e_theta_deg"] == pytest.approx(8 * 360 / 2, rel=1e-9)  # mean of a ramp to 2880 deg
    assert m["e_theta_max_deg"] == pytest.approx(2880.0)
    assert m["revolutions"] == pytest.approx(8.0) and m["e_theta_revolutions"] == pytest.approx(8.0)


def test_a_run_beyond_the_horizon_limit_is_refused_before_planning(tmp_path, monkeypatch, capsys):
    def no_planning(*_args, **_kwargs):
        raise AssertionError("planned although the run is over the limit")

    monkeypatch.setattr(run_module, "plan_waypoints", no_planning)
    far = {"waypoints": [_state(0.0, 0.0), _state(1e6, 0.1)], "scenario": "far"}
    with pytest.raises(ConfigError, match=r"lasts 1e\+06 s .*over guards.max_duration_s = 3600 s; .*"
                                          r"--set guards.max_duration_s=1\.01e\+06"):
        run_experiment(resolve_config(far), None)
    assert main(["run", _scenario_file(tmp_path, far), "--out", str(tmp_path / "r")]) == 2
    assert "guards.max_duration_s" in capsys.readouterr().err and not (tmp_path / "r").exists()
    raised = resolve_config(far, overrides={"guards": {"max_duration_s": 2e6}})
    with pytest.raises(ConfigError, match=r"would need about \d+ MB .*over guards.max_memory_mb = 2000; "
                                          r".*--set guards.max_memory_mb=\d+"):
        run_experiment(raised, None)


def test_out_is_checked_before_planning(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(run_module, "plan_waypoints", lambda *a, **k: pytest.fail("planned before checking --out"))
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    assert main(["run", "circle", "--out", str(a_file)]) == 2
    assert f"--out {a_file}: is a file, not a folder" in capsys.readouterr().err
    assert main(["run", "circle", "--out", str(tmp_path / "no" / "such" / "run")]) == 2
    assert f"the parent folder {tmp_path / 'no' / 'such'} does not exist" in capsys.readouterr().err
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "x").write_text("")
    assert main(["run", "circle", "--out", str(tmp_path / "used")]) == 2
    assert "exists and is not empty; choose a new folder, or pass --overwrite" in capsys.readouterr().err


@pytest.mark.parametrize(("guards", "message"), [
    ({"max_position_error_m": -1}, r"guards.max_position_error_m must be a positive number, got -1"),
    ({"on_floor": "yes"}, r"guards.on_floor must be true or false, got 'yes'"),
    ({"max_heading": 3}, r"guards: unknown key\(s\) \['max_heading'\]"),
])
def test_bad_guards_are_refused_by_field(guards, message):
    with pytest.raises(ConfigError, match=message):
        GuardConfig.from_config({"guards": guards})


def test_a_microsecond_segment_is_refused_naming_the_waypoints():
    tiny = {"waypoints": [_state(0.0, 0.0), _state(1e-6, 0.0)], "scenario": "tiny"}
    with pytest.raises(ConfigError, match=r"waypoints: segment 0 \(t = 0 s to 1e-06 s\) lasts 1e-06 s, shorter than "
                                          r"one controller period 0.02 s \(controller.rate_hz = 50\); space the waypoint times"):
        run_experiment(resolve_config(tiny), None)


def test_tvlqr_set_up_in_chunks_gives_the_same_gains(monkeypatch):
    from flatfloor.experiments.run import build_setup
    from flatfloor.system.registry import build_component

    config = resolve_config(_arc(3))
    setup = build_setup(config)
    plan, _ = run_module.plan_waypoints(setup)
    whole = build_component("controller", config["controller"], setup.context)
    whole.reset(plan.trajectory)
    monkeypatch.setattr(tvlqr, "_CHUNK", 7)  # 101 steps in 15 chunks
    chunked = build_component("controller", config["controller"], setup.context)
    chunked.reset(plan.trajectory)
    assert np.array_equal(whole.gains, chunked.gains)


def test_edge_inputs_of_the_commands_get_clean_errors(tmp_path, capsys):
    assert main(["floor", "show", "flat", "-o", str(tmp_path / "x.xyz")]) == 2
    err = capsys.readouterr().err
    assert "unknown image format '.xyz'; use one of" in err and ".png" in err
    assert main(["floor", "show", "flat", "-o", str(tmp_path / "x.png"), "--dpi", "0"]) == 2
    assert "--dpi 0: expected a positive resolution" in capsys.readouterr().err
    assert main(["floor", "show", "flat", "-o", str(tmp_path / "missing" / "x.png")]) == 2
    assert f"the folder {tmp_path / 'missing'} does not exist" in capsys.readouterr().err
    assert main(["simulate", "--duration", "-5", "--out", str(tmp_path / "sim")]) == 2
    assert "--duration -5: expected a positive number of simulated seconds" in capsys.readouterr().err
    assert not (tmp_path / "sim").exists()
    assert main(["simulate", "--duration", "0.5", "--out", str(tmp_path / "sim")]) == 0
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "sim"), "--dpi", "0"]) == 2
    assert "--dpi 0: expected a positive resolution" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "sim"), "-o", str(tmp_path / "missing" / "dir" / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert f"the folder {tmp_path / 'missing' / 'dir'} does not exist" in err or "rendering needs the 'viz'" in err
    assert not (tmp_path / "missing").exists()
    assert main(["simulate", "--duration", "0.5", "--out", str(tmp_path / "sim")]) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert main(["simulate", "--duration", "0.5", "--out", str(tmp_path / "sim"), "--overwrite"]) == 0


def test_the_guard_as_the_loops_stop_check_reads_the_logged_row_as_check_does():
    from flatfloor.core.messages import Measurement, ValveCommand
    from flatfloor.core.trajectory import Trajectory
    from flatfloor.system.guards import DivergenceGuard
    from flatfloor.system.log import SeriesLog
    from flatfloor.system.schedule import Schedule

    t = np.linspace(0.0, 2.0, 201)
    xs = np.zeros((201, 7))
    xs[:, 0] = 0.1 * t
    xdot = np.zeros_like(xs)
    xdot[:, 0] = 0.1
    traj = Trajectory(t, xs, np.zeros((201, 9)), xdot)
    guard = DivergenceGuard(GuardConfig(max_position_error_m=0.05, max_heading_error_deg=10.0), traj, 0.01,
                            (-1.0, 0.12, -1.0, 1.0))
    schedule = Schedule.for_rates(1e-3, 100.0, 50.0, 50.0, 2.0)
    log = SeriesLog(schedule, 8, 9)
    rng = np.random.default_rng(0)
    command = ValveCommand(np.zeros(8, bool), 0.0)
    verdicts = []
    for k in range(150):
        x = xs[k] + rng.normal(0.0, [0.02, 0.02, 0.1, 0, 0, 0, 0])
        if k == 140:
            x[:3] = xs[k, :3]  # on the plan, which has left the floor area (x > 0.12 m)
        row = log.record(10 * k, t[k], x, Measurement(t[k], x), command, np.zeros(3))
        verdicts.append(guard(log, row))
        assert verdicts[-1] == guard.check(t[k], x)
    kinds = {v.split(" ")[0] if v else None for v in verdicts}
    assert kinds >= {None, "position", "heading"}, kinds
    assert verdicts[140] is not None and "left the floor area" in verdicts[140]
