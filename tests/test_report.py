"""The HTML report: content, the paper's Table 2, and a real headless browser loading it."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from flatfloor.cli import main
from flatfloor.experiments.paper import PAPER_TABLE2
from flatfloor.io.runfolder import read_run
from flatfloor.viz.demo import synthetic_circle_run
from flatfloor.viz.report import paper_case, write_report

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install -y chromium); the browser test is skipped"
)


def tiny_mp4(path: Path, n: int = 6) -> Path:
    """An H.264 MP4 made without OpenGL (a moving gradient), so the test needs no GPU."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="imageio-ffmpeg is not installed ('.[viz]')")
    w = imageio_ffmpeg.write_frames(str(path), (64, 48), fps=5, codec="libx264", pix_fmt_out="yuv420p",
                                    macro_block_size=2, ffmpeg_log_level="error")
    w.send(None)
    for k in range(n):
        frame = np.zeros((48, 64, 3), np.uint8)
        frame[..., 0] = (np.arange(64) * 4 + 20 * k) % 256
        frame[..., 2] = 128
        w.send(frame)
    w.close()
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    path = synthetic_circle_run(tmp_path_factory.mktemp("report") / "run", duration=4.0, scenario="circle_map")
    tiny_mp4(path / "run.mp4")
    return path


def test_paper_case_from_config_keys():
    assert paper_case({"scenario": "circle_flat"}) == ("circle_flat", "config.scenario")
    assert paper_case({"paper_case": "line_map", "scenario": "x"})[0] == "line_map"
    assert paper_case({"case": "semicircle_map"})[0] == "semicircle_map"
    assert paper_case({"scenario": "circle", "floor": "flat"})[0] == "circle_flat"
    assert paper_case({"scenario": "line", "floor": "default"})[0] == "line_map"
    assert paper_case({"scenario": "line", "floor": "flat"}) is None  # the paper has no such column
    assert paper_case({"scenario": "my_own"}) is None


def test_report_is_self_contained_with_metrics_paper_table_figures_and_video(run_dir):
    page = write_report(read_run(run_dir)).read_text()
    assert (run_dir / "figures" / "ground_track.png").is_file()  # drawn because the folder had none
    assert 'id="metrics"' in page and 'id="paper-table2"' in page
    for key in ("e_x", "e_y", "e_xy", "e_theta_deg", "firings_per_s", "impulse_Ns", "wheel_saturated_s",
                "plan_s", "wall_s", "seed"):
        assert f"<code>{key}</code>" in page
    paper = PAPER_TABLE2["circle_map"]
    assert f"{paper['e_xy'] * 100:.2f}" in page and f"{paper['e_theta_deg']:.2f}" in page
    assert page.count('src="data:image/png;base64,') == len(list((run_dir / "figures").glob("*.png"))) >= 5
    assert 'src="data:video/mp4;base64,' in page
    assert not re.search(r'(src|href)="(?!data:)', page), "the page links to an outside resource"


def test_cli_report_and_bad_run_folders(run_dir, tmp_path, capsys):
    assert main(["report", str(run_dir), "-o", str(tmp_path / "r.html")]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "r.html")
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "not a directory" in capsys.readouterr().err
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    text = (old / "config.yaml").read_text().replace("run_format: 1", "run_format: 0")
    (old / "config.yaml").write_text(text)
    assert main(["report", str(old)]) == 2
    err = capsys.readouterr().err
    assert "run_format is 0" in err and "re-run it with this version" in err
    (old / "config.yaml").write_text(text.replace("run_format: 0", "run_format: 1"))
    (old / "metrics.json").unlink()
    assert main(["report", str(old)]) == 2
    assert "metrics.json is missing" in capsys.readouterr().err
    assert main(["report", str(run_dir), "--video", str(tmp_path / "none.mp4")]) == 2
    assert "no such file" in capsys.readouterr().err


def _chromium(args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp}", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=8000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@needs_chromium
def test_report_loads_in_headless_chromium(run_dir, tmp_path):
    page = write_report(read_run(run_dir))
    url = page.resolve().as_uri()
    proc = _chromium(["--dump-dom", url], tmp_path / "profile1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    match = re.search(r'<pre id="selfcheck" data-status="(\w+)"[^>]*>(.*?)</pre>', proc.stdout, re.S)
    assert match, "the self-check did not run: " + proc.stdout[:500]
    status, result = match.group(1), json.loads(match.group(2).replace("&quot;", '"'))
    assert status == "ok", result
    n_png = len(list((run_dir / "figures").glob("*.png")))
    assert result["images"] == n_png and result["broken"] == []
    assert result["errors"] == [] and result["tables"] == 2 and result["paper_table"] is True
    assert result["metrics_rows"] >= 10
    assert result["video"]["error"] is None and result["video"]["width"] == 64  # the MP4 decodes in the browser
    console = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln]
    assert console == [], console  # the page logs nothing: no errors, no warnings

    shot = tmp_path / "report.png"
    proc = _chromium(["--hide-scrollbars", "--window-size=1200,1600", f"--screenshot={shot}", url],
                     tmp_path / "profile2")
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB"))
    assert img.shape[:2] == (1600, 1200)
    assert img.std() > 20  # text, tables and figures, not a blank page
