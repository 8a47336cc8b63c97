"""Campaigns in-process: rows against independent runs, statistics, criteria, run folders
of failed runs, resume, Ctrl-C, the command and the report page."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from flatfloor import ConfigError
from flatfloor.cli import main
from flatfloor.experiments import run_experiment
from flatfloor.experiments.campaign import load_campaign, run_campaign
from flatfloor.experiments.campaign_criteria import METRICS
from flatfloor.experiments.campaign_store import CampaignStore, read_table

TINY = {"waypoints": [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 2.0, "x": 0.55, "y": 1.5},
                      {"t": 4.0, "x": 0.6, "y": 1.5}]}
FIRINGS_BOUND = 3.6  # splits the tiny campaign's runs: some fire more often, some less


def write_campaign(folder: Path, **change) -> Path:
    (folder / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    raw = {"name": "tiny", "scenarios": ["tiny.yaml"], "floors": ["flat"],
           "grid": {"modulator.threshold": [0.7, 0.8]}, "seeds": "0..2", "batch_size": 2,
           "criteria": ["e_xy_p95 <= 0.02", f"firings_per_s_max <= {FIRINGS_BOUND}"], **change}
    path = folder / "campaign.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    campaign = load_campaign(write_campaign(folder))
    calls = []
    result = run_campaign(campaign, folder / "out", workers=0, progress=calls.append)
    return campaign, result, calls


def test_rows_are_the_runs_of_the_campaign_and_match_independent_runs(done):
    campaign, result, _ = done
    assert [r["run_id"] for r in result.rows] == [r.run_id for r in campaign.runs]
    assert result.ran == 6 and result.skipped == 0 and result.complete
    assert set(METRICS) <= set(result.rows[0])  # criteria may name every metric a run reports
    for i in (0, 4):  # planned and set up from scratch, as `flatfloor run` does
        spec = campaign.runs[i]
        alone = run_experiment(spec.config, None, figures=False).metrics
        row = result.rows[i]
        assert row["seed"] == spec.params["seed"] and row["modulator.threshold"] == spec.params["modulator.threshold"]
        assert row["openings"] == alone["openings"]
        for key in ("e_xy", "e_theta_deg", "e_xy_max", "impulse_Ns"):
            assert row[key] == pytest.approx(alone[key], rel=1e-9, abs=1e-12), key


def test_group_statistics_criteria_and_failed_run_folders(done):
    _, result, calls = done
    assert [g["n"] for g in result.summary] == [3, 3]
    for group in result.summary:
        members = [r for r in result.rows if r["group"] == group["group"]]
        exy = np.array([r["e_xy"] for r in members])
        assert group["metrics"]["e_xy"]["p95"] == pytest.approx(np.percentile(exy, 95))
        assert group["metrics"]["e_xy"]["max"] == exy.max()
        firings = max(r["firings_per_s"] for r in members)
        assert group["criteria"][1] == {"text": f"firings_per_s_max <= {FIRINGS_BOUND}", "value": firings,
                                        "passed": firings <= FIRINGS_BOUND}
        assert group["failures"] == sum(r["firings_per_s"] > FIRINGS_BOUND for r in members)
    broken = {r["run_id"] for r in result.rows if r["broken"]}
    assert 0 < len(broken) < 6, "the bound should split the runs; move FIRINGS_BOUND"
    assert result.passed is False
    kept = {p.name for p in (result.path / "runs").iterdir()}
    assert kept == broken  # full run folders only for runs that broke a criterion
    one = sorted(broken)[0]
    metrics = json.loads((result.path / "runs" / one / "metrics.json").read_text())
    assert metrics["e_xy"] == next(r["e_xy"] for r in result.rows if r["run_id"] == one)
    table = read_table(result.table_path)
    assert len(table) == 6 and table[0]["run_id"] == result.rows[0]["run_id"]
    assert {"modulator.threshold", "seed", "e_xy", "status", "group"} <= set(table[0])
    assert calls[0].rows == [] and [c.done for c in calls] == [0, 2, 4, 6]
    assert calls[-1].failures == len(broken)
    summary = json.loads((result.path / "summary.json").read_text())
    assert summary["complete"] and summary["passed"] is False and len(summary["groups"]) == 2


def test_a_campaign_run_again_skips_the_stored_runs(done):
    campaign, result, _ = done
    batches = {p: p.stat().st_mtime_ns for p in (result.path / "batches").glob("*.json")}
    again = run_campaign(campaign, result.path, workers=0)
    assert again.ran == 0 and again.skipped == 6
    assert again.rows == result.rows
    assert {p: p.stat().st_mtime_ns for p in (result.path / "batches").glob("*.json")} == batches


def test_ctrl_c_leaves_a_consistent_table_and_the_rest_runs_on_resume(done, tmp_path):
    campaign, first, _ = done
    out = tmp_path / "out"

    def interrupt(p):
        if p.rows:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, out, workers=0, progress=interrupt)
    table = read_table(out / first.table_path.name)
    assert [r["run_id"] for r in table] == [r.run_id for r in campaign.runs[:2]]  # one whole batch
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stored"] == 2 and summary["complete"] is False and summary["passed"] is False
    assert not [p for p in out.rglob("*") if p.name.endswith((".tmp", ".partial"))]  # no half-written files
    (out / "batches" / "garbled.json").write_text('{"format": "flatfloor.campaign.ba')  # a foreign, broken file
    rest = run_campaign(campaign, out, workers=0)
    assert rest.ran == 4 and rest.skipped == 2
    assert [{k: v for k, v in r.items() if k != "traceback"} for r in rest.rows] == first.rows


def test_the_command_exits_on_the_verdict_and_refuses_bad_files(done, tmp_path, capsys):
    _campaign, result, _ = done
    folder = result.path.parent
    assert main(["campaign", str(folder / "campaign.yaml"), "--out", str(result.path), "--workers", "0",
                 "--no-report"]) == 1
    out = capsys.readouterr().out
    assert "0 runs in" in out and "6 already stored" in out and "FAILED" in out
    lenient = write_campaign(folder, criteria=["e_xy_p95 <= 0.02", "diverged == 0"])  # same runs, new bounds
    assert main(["campaign", str(lenient), "--out", str(result.path), "--workers", "0", "--no-report"]) == 0
    assert "PASSED" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"seeds": "0..2", "reality": {"preset": "wobbly"}}))
    assert main(["campaign", str(bad), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "field 'reality.preset': unknown reality preset 'wobbly'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before anything was written
    write_campaign(folder)  # restore the fixture's file


def test_results_folder_must_be_a_folder(done, tmp_path):
    campaign = done[0]
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match=r"exists and is not a folder"):
        run_campaign(campaign, blocker, workers=0)
    with pytest.raises(ConfigError, match=r"workers must be a non-negative integer"):
        run_campaign(campaign, tmp_path / "o", workers=-1)


def test_report_page_and_figures(done, tmp_path):
    from flatfloor.viz.campaign_report import write_campaign_report

    result = done[1]
    page = write_campaign_report(result.path, tmp_path / "report.html")
    text = page.read_text()
    figures = sorted(p.name for p in (result.path / "figures").glob("*.png"))
    assert figures == ["cdf_e_xy.png", "e_xy_vs_modulator_threshold.png", "worst_runs.png"]
    assert text.count("<img ") == 3 and text.count("data:image/png;base64,") == 3
    assert 'id="criteria"' in text and 'id="stats"' in text and 'id="selfcheck"' in text
    summary = json.loads((result.path / "summary.json").read_text())  # the last verdict on these runs
    assert ("PASSED" if summary["passed"] else "FAILED") in text
    verdicts = [v["passed"] for g in summary["groups"] for v in g["criteria"]]
    assert text.count(" ok</td>") == sum(verdicts) and text.count(" FAIL</td>") == len(verdicts) - sum(verdicts)
    assert os.path.getsize(page) < 2_000_000
    with pytest.raises(ConfigError, match=r"no summary.json"):
        write_campaign_report(tmp_path)
    assert CampaignStore(tmp_path).finished() == ({}, {})


def test_the_table_falls_back_to_csv_without_pyarrow(done, tmp_path, monkeypatch):
    from flatfloor.experiments import campaign_store

    monkeypatch.setattr(campaign_store, "table_format", lambda: "csv")
    rows = done[1].rows
    path = CampaignStore(tmp_path).write_table(rows)
    assert path.name == "results.csv"
    back = read_table(path)
    assert [r["run_id"] for r in back] == [r["run_id"] for r in rows]
    assert float(back[0]["e_xy"]) == rows[0]["e_xy"]  # repr round trip of floats


def test_a_column_of_mixed_kinds_is_written_as_text(tmp_path):
    rows = [{"run_id": "a", "x": 0.7, "q": [1, 2]}, {"run_id": "b", "x": "auto", "q": None}]
    back = read_table(CampaignStore(tmp_path).write_table(rows))
    assert [r["x"] for r in back] == ["0.7", "auto"] and [r["q"] for r in back] == ["[1,2]", None]


def test_keep_runs_writes_every_run_folder(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path, seeds="0..1", grid={}, criteria=[]))
    result = run_campaign(campaign, tmp_path / "out", workers=0, keep_runs=True)
    assert result.passed and sorted(p.name for p in (tmp_path / "out" / "runs").iterdir()) == \
        sorted(r["run_id"] for r in result.rows)
    series = json.loads((tmp_path / "out" / "runs" / result.rows[1]["run_id"] / "metrics.json").read_text())
    assert series["seed"] == 1 and series["e_xy"] == result.rows[1]["e_xy"]


def test_run_status_from_the_largest_error_non_finite_metrics_and_the_runs_own_word():
    from flatfloor.experiments.campaign_worker import run_status

    assert run_status({"e_xy": 0.01, "e_xy_max": 0.49}, 0.5) == "ok"
    assert run_status({"e_xy": 0.01, "e_xy_max": 0.51}, 0.5) == "diverged"
    assert run_status({"e_xy": float("nan"), "e_xy_max": 0.1}, 0.5) == "diverged"
    assert run_status({"e_xy": 0.01, "e_xy_max": 0.1, "status": "failsafe"}, 0.5) == "failsafe"


CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install -y chromium); "
                    "the browser test is skipped")
def test_report_loads_in_headless_chromium(done, tmp_path):
    from flatfloor.viz.campaign_report import write_campaign_report

    page = write_campaign_report(done[1].path, tmp_path / "report.html")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=8000", "--dump-dom",
           page.resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    match = re.search(r'<pre id="selfcheck" data-status="(\w+)"[^>]*>(.*?)</pre>', proc.stdout, re.S)
    assert match, "the self-check did not run: " + proc.stdout[:500]
    result = json.loads(match.group(2).replace("&quot;", '"'))
    assert match.group(1) == "ok", result
    assert result["images"] == 3 and result["broken"] == [] and result["errors"] == [] and result["tables"] == 3


def test_the_controller_is_set_up_once_per_plan_and_process(tmp_path, monkeypatch):
    from flatfloor.control.tvlqr import TVLQRController

    calls = []
    original = TVLQRController.reset
    monkeypatch.setattr(TVLQRController, "reset", lambda self, traj: (calls.append(traj), original(self, traj)))
    campaign = load_campaign(write_campaign(tmp_path, seeds="0..2", set={"controller.rate_hz": 25}, criteria=[],
                                            grid={"modulator.threshold": [0.7, 0.8]}))
    result = run_campaign(campaign, tmp_path / "out", workers=0)
    assert len(result.rows) == 6 and len(calls) == 1  # one plan, one controller set-up, six runs
    assert len({r["e_xy"] for r in result.rows}) == 6  # ... and six different runs
