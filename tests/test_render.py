"""Videos of run folders: MP4 that decodes, frames that show the run, plumes that show valves."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="mujoco is not installed (pip install -e '.[viz]')")
imageio = pytest.importorskip("imageio", reason="imageio is not installed (pip install -e '.[viz]')")

from flatfloor.cli import main  # noqa: E402
from flatfloor.io.runfolder import read_run, write_run  # noqa: E402
from flatfloor.model.platform import Platform  # noqa: E402
from flatfloor.viz import render  # noqa: E402
from flatfloor.viz.demo import synthetic_circle_run  # noqa: E402
from flatfloor.viz.render import RenderError, RenderOptions, gl_backend, render_frames, render_run  # noqa: E402


@pytest.fixture(scope="module")
def gl():
    try:
        return gl_backend()
    except RenderError as exc:
        pytest.skip(f"no offscreen OpenGL backend on this machine: {exc}")


@pytest.fixture(scope="module")
def circle_run(gl, tmp_path_factory):
    return read_run(synthetic_circle_run(tmp_path_factory.mktemp("circle") / "run", duration=4.0, rate=50.0))


def still_run(path, valve_from: float = 1.0):
    """The platform standing still on a flat floor; thruster 0 open from ``valve_from``."""
    t = np.arange(0, 2.0 + 1e-9, 0.02)
    x = np.tile([0.5, 0.5, 0.3, 0, 0, 0, 0], (t.size, 1)).astype(float)
    valves = np.zeros((t.size, 8), bool)
    valves[t >= valve_from, 0] = True
    series = {"t": t, "x_true": x, "y_meas": x, "valves": valves, "tau": np.zeros(t.size),
              "floor_wrench": np.zeros((t.size, 3)), "x_ref": x}
    return read_run(write_run(path, {"platform": Platform.default().to_dict(), "floor": "flat"}, series))


def test_mp4_decodes_with_the_frame_count_and_size_asked_for(circle_run, tmp_path):
    calls = []
    opts = RenderOptions(speedup=2.0, fps=10.0, width=320, height=240)
    (mp4,) = render_run(circle_run, tmp_path / "run.mp4", opts, progress=lambda k, n: calls.append((k, n)))
    frames = np.stack(list(imageio.v3.imiter(mp4)))
    assert frames.shape == (21, 240, 320, 3)  # 4 s / (2 / 10) s + 1
    assert calls[0] == (0, 21) and calls[-1] == (21, 21)
    meta = imageio.v3.immeta(mp4, plugin="FFMPEG")
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    # Content: the floor's colours and the stack, not a blank frame; and it moves.
    assert frames[10].std() > 20
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0


@pytest.mark.parametrize("camera", ["top", "follow", "oblique"])
def test_a_plume_shows_while_its_valve_is_open(gl, tmp_path, camera):
    run = still_run(tmp_path / "still")
    opts = RenderOptions(camera=camera, width=320, height=240)
    off, on = render_frames(run, [0.5, 1.5], opts)
    band = slice(40, 200)  # leave out the text overlay at top and bottom
    diff = np.abs(on[band].astype(int) - off[band].astype(int)).sum(axis=2)
    changed = diff > 60
    assert changed.sum() > 30, f"the plume changed only {changed.sum()} pixels"
    # What changed is orange: red high, blue low.
    px = on[band][changed].astype(int)
    assert np.median(px[:, 0] - px[:, 2]) > 60


def test_gif_and_cli(circle_run, tmp_path, capsys):
    out = tmp_path / "v.mp4"
    rc = main(["render", str(circle_run.path), "-o", str(out), "--gif", "--speedup", "4", "--fps", "5",
               "--width", "160", "--height", "120", "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out), str(out.with_suffix(".gif"))]
    gif = imageio.v3.imread(out.with_suffix(".gif"), index=None)
    assert gif.shape[0] == 6 and gif.shape[1:3] == (120, 160)  # 4 s / (4 / 5) s + 1


def test_cli_reports_bad_input(tmp_path, capsys):
    assert main(["render", str(tmp_path / "missing")]) == 2
    assert "not a directory" in capsys.readouterr().err
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "config.yaml").write_text("run_format: 1\n")
    assert main(["render", str(tmp_path / "half")]) == 2
    assert "timeseries.npz is missing" in capsys.readouterr().err
    with pytest.raises(RenderError, match="width must be an even number"):
        RenderOptions(width=321)
    with pytest.raises(RenderError, match="camera must be one of"):
        RenderOptions(camera="side")


def test_no_gl_backend_gives_a_clear_error(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_probe", lambda backend: f"lib{backend}.so: cannot open shared object file")
    gl_backend.cache_clear()
    try:
        with pytest.raises(RenderError, match=r"no OpenGL backend .*apt-get install libegl1.*apt-get install libosmesa6"):
            gl_backend()
    finally:
        gl_backend.cache_clear()
