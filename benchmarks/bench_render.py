"""Render speed: frames per second of ``flatfloor render`` at 640 x 480.

    python -m benchmarks render [--repeats N] [--frames N] [--width W --height H]

Renders a synthetic circle run on the default map (:func:`flatfloor.viz.demo.
synthetic_circle_run`) with each camera, with and without shadows, and reports the
median frames per second over ``--repeats`` batches of ``--frames`` frames (scene
drawing, pixel read-back and text overlay; no encoding). Then one end-to-end
:func:`flatfloor.viz.render.render_run` (H.264 encoding included) gives the encoder's share.
From these it estimates the wall time to render a 200 s run at 10x speed-up and 30 fps
(600 frames). The OpenGL backend and renderer are printed: with software GL (Mesa
llvmpipe) expect tens of frames per second, with a GPU hundreds.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

RUN_S, SPEEDUP, FPS = 200.0, 10.0, 30.0


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks render")
    p.add_argument("--repeats", type=int, default=5, help="batches per configuration (default 5)")
    p.add_argument("--frames", type=int, default=20, help="frames per batch (default 20)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    return p.parse_args(argv)


def _gl_renderer() -> str:
    try:
        from OpenGL import GL

        return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception:  # informative only
        return "?"


def main(argv: list[str]) -> int:
    args = _parse(argv)
    from flatfloor.viz.render import RenderError, RenderOptions, RunScene, gl_backend, render_run

    try:
        backend = gl_backend()
    except RenderError as exc:
        print(f"skipped: {exc}")
        return 0
    from flatfloor.io.runfolder import read_run
    from flatfloor.io.runmodel import run_floor, run_platform
    from flatfloor.viz.demo import synthetic_circle_run

    with tempfile.TemporaryDirectory() as tmp:
        run = read_run(synthetic_circle_run(Path(tmp) / "run", duration=60.0, rate=100.0))
        platform, floor = run_platform(run), run_floor(run)
        n_total = int(RUN_S / SPEEDUP * FPS)
        print(f"backend {backend}; {args.width} x {args.height}; median of {args.repeats} x {args.frames} frames")
        results = {}
        for shadows in (False, True):
            for camera in ("top", "follow", "oblique"):
                opts = RenderOptions(camera=camera, width=args.width, height=args.height, shadows=shadows)
                start = time.perf_counter()
                scene = RunScene(run.series, platform, floor, opts)
                setup = time.perf_counter() - start
                if not results:
                    print(f"OpenGL renderer: {_gl_renderer()}")
                rates = []
                t, step = 1.0, SPEEDUP / FPS
                prev = None
                scene.frame(t)  # first frame uploads textures; not timed
                for _ in range(args.repeats):
                    start = time.perf_counter()
                    for _ in range(args.frames):
                        t = 1.0 + (t + step - 1.0) % 55.0
                        scene.frame(t, prev)
                        prev = t
                    rates.append(args.frames / (time.perf_counter() - start))
                scene.close()
                fps = statistics.median(rates)
                results[(camera, shadows)] = fps
                print(f"  {camera:<8} shadows {'on ' if shadows else 'off'}: {fps:6.1f} frames/s "
                      f"(spread {min(rates):.1f}-{max(rates):.1f}; scene setup {setup:.2f} s)")
        # End to end, encoding included: 20 s of the run at 10x and 30 fps = 60 frames.
        opts = RenderOptions(camera="top", width=args.width, height=args.height, t_end=20.0)
        start = time.perf_counter()
        render_run(run, Path(tmp) / "bench.mp4", opts)
        wall = time.perf_counter() - start
        n = int(20.0 / (SPEEDUP / FPS)) + 1
        e2e = n / wall
        print(f"  end to end (top, shadows off, H.264, scene setup included): {e2e:.1f} frames/s")
        best = results[("top", False)]
        print(f"estimate for a {RUN_S:.0f} s run at {SPEEDUP:g}x and {FPS:g} fps ({n_total} frames): "
              f"{n_total / e2e:.0f} s end to end (top view); drawing alone "
              f"{n_total / best:.0f} s (top) to {n_total / min(results.values()):.0f} s (slowest view, shadows on)")
    return 0
