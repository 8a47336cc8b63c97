"""Closed-loop speed: the paper's 200 s circle, plant at 1 ms with the full tracker
(mocap 100 Hz, Kalman filter, TVLQR + allocation + modulation at the preset's rate).

Planning and the TVLQR set-up (linearisation, discretisation, Riccati) are timed
separately from the loop. Medians over repeats.

``--hardware=SEEDS`` (e.g. ``--hardware=0..3``) instead runs the default preset on the
paper's line, default map, on the hardware reality's instances ``SEEDS`` (run seed 0)
and accounts for the firings (issue 12, docs/tuning.md): firings/s, and per body axis
the impulse the thrusters gave against the impulse the true floor's push and the plan's
acceleration needed (each 2 s window's net, summed: a pulse that a later one in the
window undoes counts in the first and not in the second). ``--set=KEY=VALUE`` (YAML
value, dotted key) changes the config, e.g. ``--set=detector=null``.
"""

from __future__ import annotations

import statistics

import numpy as np
import yaml

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints

REPEATS = 3
WINDOW_S = 2.0
"""Window (s) over which the impulse needed and given are netted (see the module notes)."""


def _seeds(text: str) -> list[int]:
    first, sep, last = text.partition("..")
    return list(range(int(first), int(last) + 1)) if sep else [int(v) for v in text.split(",")]


def impulse_account(series: dict, platform, window_s: float = WINDOW_S) -> dict:
    """Per body axis (x, y): impulse needed (the true floor's push and the plan's
    acceleration, netted per window) and impulse given (every open valve's nominal
    thrust), N s; and the openings per second."""
    t, x, x_ref = series["t"], series["x_true"], series["x_ref"]
    dt = float(t[1] - t[0])
    valves = np.asarray(series["valves"], dtype=float)
    need = platform.mass * np.gradient(x_ref[:, 3:5], dt, axis=0) - series["floor_wrench"][:, :2]
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    need_body = np.c_[c * need[:, 0] + s * need[:, 1], -s * need[:, 0] + c * need[:, 1]]
    given = (valves * platform.thrust) @ platform.wrench_matrix[:2, 1:].T
    k = max(int(round(window_s / dt)), 1)
    n = len(t) // k
    needed = [float(sum(abs(need_body[j * k:(j + 1) * k, a].sum()) * dt for j in range(n))) for a in (0, 1)]
    gross = [float(np.abs(given[:, a]).sum() * dt) for a in (0, 1)]
    openings = int((np.diff(valves, axis=0) > 0).sum())
    return {"firings_per_s": openings / float(t[-1] - t[0]), "needed_Ns": needed, "given_Ns": gross}


def _hardware(seeds: list[int], sets: dict) -> int:
    for seed in seeds:
        config = resolve_config("line", preset="default", overrides={
            "floor": "default", "seed": 0, "reality": {"preset": "hardware", "seed": seed}, **sets})
        result = run_experiment(config, None, figures=False)
        m = result.metrics
        a = impulse_account(result.loop.series, build_setup(config).platform)
        print(f"  hardware {seed:3d}: e_xy {m['e_xy'] * 100:.3f} cm, e_theta {m['e_theta_deg']:.3f} deg, firings "
              f"{a['firings_per_s']:.3f}/s, false alarms {m.get('false_alarms', 0)}; along track needed "
              f"{a['needed_Ns'][0]:.1f} / given {a['given_Ns'][0]:.1f} N s, across needed {a['needed_Ns'][1]:.1f} / "
              f"given {a['given_Ns'][1]:.1f} N s")
    return 0


def main(argv: list[str]) -> int:
    hardware = [a.partition("=")[2] for a in argv if a.startswith("--hardware=")]
    if hardware:
        sets: dict = {}
        for a in argv:
            if a.startswith("--set="):
                key, _, value = a[len("--set="):].partition("=")
                node = sets
                *head, last = key.split(".")
                for part in head:
                    node = node.setdefault(part, {})
                node[last] = yaml.safe_load(value)
        return _hardware(_seeds(hardware[-1]), sets)
    config = resolve_config("circle", preset="default")
    plans = [plan_waypoints(build_setup(config)) for _ in range(REPEATS)]
    plan = plans[0][0]
    print(f"planning the 40-segment circle: median {statistics.median(p[1] for p in plans):.3f} s")
    for preset in ("default", "paper"):
        for floor in ("flat", "default"):
            cfg = resolve_config("circle", preset=preset, overrides={"floor": floor})
            runs = [run_experiment(cfg, None, plan=plan, figures=False).metrics for _ in range(REPEATS)]
            wall = statistics.median(m["wall_s"] for m in runs)
            setup = statistics.median(m["controller_setup_s"] for m in runs)
            print(f"  {preset:>7} preset, {floor:>7} floor: loop {wall:.2f} s for {runs[0]['duration_s']:.0f} s "
                  f"= {runs[0]['duration_s'] / wall:.0f}x real time; TVLQR set-up {setup:.2f} s")
    return 0
