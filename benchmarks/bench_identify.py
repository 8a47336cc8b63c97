"""Identification on drawn hardware instances (issue 11, items 4-5).

For each reality seed: run the excitation of ``flatfloor identify --excite`` (600 s) on
``--reality hardware --reality-seed N`` (or reuse its run folder), identify the platform
from the log (CPU and wall time), compare every estimate with ``RUN_DIR/truth/`` against
the targets, then (``--loop``) track the paper's semicircle (``--case=semicircle,line``) on
the same hardware instance with the default tracker built on the nominal file, on the
identified one and on the true one (``RUN_DIR/truth/``: what the tracker could do knowing
the platform exactly; if even the truth tracks worse than the nominal file, the tracker
is at fault, not the identification).

    python -m benchmarks identify [--seeds=5,6] [--dir=DIR] [--run-seed=N] [--loop] [--case=semicircle,line]
                                  [--allocator=auto] [--runs=K] [--controller=tvlqr|mpc] [--preset=paper]
                                  [--no-disturbance]

``--case=circleP`` flies the built-in circle in ``P`` s with the heading along the track
(e.g. ``circle40``: 7.9 cm/s, five times the built-in circle's speed); ``--no-disturbance``
takes the Kalman filter's disturbance states and their feed-forward out of the tracker,
so that its model alone maps the wanted wrench to the thrusters.

``--run-seed`` (default: each reality seed's own) seeds the excitation run's sensor and
pulse noise; the last line gives, per estimate, the rms over the seeds of the error
over the printed 1-sigma.

``--runs=K`` tracks each case with run seeds 0..K-1 (sensor and pulse noise drawn
anew, the instance the same) for every file, and reports per metric the mean and the
paired difference against the nominal file with its standard error: a single run
differs by +-25 % with the pulse sequence alone, so one run per file cannot show
which file tracks better.

Delays are compared as what the pose log shows of them: command latency + valve delay +
the rise (fall) time constant + the motion capture's latency (not separable from pose and
command logs alone).
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

TARGETS = {"mass_%": 1.0, "inertia_%": 2.0, "com_mm": 2.0, "thrust_%": 1.0, "direction_deg": 0.5,
           "torque_%max": 2.0, "delay_ms": 5.0, "time_s": 10.0}


def _arg(argv: list[str], name: str, default: str) -> str:
    for a in argv:
        if a.startswith(f"--{name}="):
            return a.split("=", 1)[1]
    return default


def excitation_run(seed: int, folder: Path, run_seed: int | None = None) -> Path:
    """The excitation's run folder on hardware seed ``seed`` (run unless it exists),
    with run seed ``run_seed`` (sensor and pulse noise; None: the reality seed, so that
    every instance has its own noise: with one run seed for all, every instance saw the
    same motion-capture noise and the same scripted pulses' thrust noise, and their
    errors were alike, not independent trials)."""
    run_seed = seed if run_seed is None else run_seed
    run = folder / f"excite_hw{seed}_run{run_seed}"
    if (run / "manifest.json").is_file():
        return run
    from flatfloor.identification.excite import excitation_scenario

    scenario = excitation_scenario("default", 600.0)
    scenario["reality"] = {"preset": "hardware", "seed": seed}
    scenario["seed"] = run_seed
    path = folder / f"excite_hw{seed}_run{run_seed}.yaml"
    path.write_text(yaml.safe_dump(scenario, sort_keys=False))
    subprocess.run([sys.executable, "-m", "flatfloor", "run", str(path), "--out", str(run), "--overwrite",
                    "--no-figures", "--no-bag"], check=True, stdout=subprocess.DEVNULL)
    return run


def errors(run: Path):
    """Identify from ``run``; the errors against its truth, the result and the timing."""
    from flatfloor.identification.estimator import identify
    from flatfloor.identification.sources import load_log, run_nominal
    from flatfloor.model.platform import Platform

    log, cfg = load_log(run)
    nominal, floor = run_nominal(cfg)
    c0, t0 = time.process_time(), time.perf_counter()
    r = identify(log, nominal, floor)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    truth = Platform.load(run / "truth" / "platform.yaml")
    spec = yaml.safe_load((run / "truth" / "reality.yaml").read_text())["spec"]
    thrust = np.array([t.force for t in truth.thrusters])
    ang = np.array([math.atan2(t.direction[1], t.direction[0]) for t in truth.thrusters])
    torque = np.array([t.force * t.torque_arm for t in truth.thrusters])
    lat = spec["command_latency"] + spec["mocap_latency"]  # what the pose log shows of a valve's delay
    d_open = np.array([lat + t.open_delay + t.rise_time for t in truth.thrusters])
    d_close = np.array([lat + t.close_delay + t.fall_time for t in truth.thrusters])
    e = {
        "mass_%": 100 * abs(r.mass / truth.mass - 1),
        "inertia_%": 100 * abs(r.inertia / truth.inertia - 1),
        "com_mm": 1e3 * float(np.hypot(*(r.center_of_mass - np.array(truth.center_of_mass)))),
        "thrust_%": 100 * float(np.max(np.abs(r.thrust / thrust - 1))),
        "direction_deg": float(np.degrees(np.max(np.abs(np.angle(np.exp(1j * (np.arctan2(r.force[:, 1], r.force[:, 0])
                                                                                 - ang))))))),
        "torque_%max": 100 * float(np.max(np.abs(r.torque - torque)) / np.max(np.abs(torque))),
        "delay_ms": 1e3 * float(max(np.max(np.abs(r.open_delay - d_open)), np.max(np.abs(r.close_delay - d_close)))),
        "time_s": wall,
    }
    # z = error / printed 1-sigma, per estimate (1 in rms over instances: honest sigmas)
    z = {"thrust": (r.thrust - thrust) / np.asarray(r.sigma["thrust"]),
         "direction": np.angle(np.exp(1j * (np.arctan2(r.force[:, 1], r.force[:, 0]) - ang)))
         / np.asarray(r.sigma["direction_rad"]),
         "torque": (r.torque - torque) / np.asarray(r.sigma["torque"]),
         "mass": np.atleast_1d((r.mass - truth.mass) / float(r.sigma["mass"])),
         "inertia": np.atleast_1d((r.inertia - truth.inertia) / float(r.sigma["inertia"])),
         "com": (r.center_of_mass - np.array(truth.center_of_mass)) / np.asarray(r.sigma["com"]),
         "delays": np.concatenate([(r.open_delay - d_open) / np.asarray(r.sigma["open"]),
                                   (r.close_delay - d_close) / np.asarray(r.sigma["close"])])}
    extra = {"cpu_s": cpu, "z": z, "thrust_%": (100 * (r.thrust / thrust - 1), 100 * np.asarray(r.sigma["thrust"]) / thrust),
             "blowdown": (r.blowdown, spec["blowdown"]),
             "torque_gain": (r.torque_gain, truth.wheel.torque_gain),
             "viscous": (r.viscous_friction, truth.wheel.viscous_friction),
             "coulomb": (r.coulomb_friction, truth.wheel.coulomb_friction),
             "motor_delay": (r.info["motor_delay_s"], spec["command_latency"]),
             "pulse_noise": (r.info["pulse_noise"], spec["thrust_noise"])}
    return e, extra, r, nominal


LOOP_METRICS = ("e_xy_cm", "e_theta_deg", "firings_per_s", "impulse_Ns", "wheel_momentum_rms_Nms", "disturbance_N",
                "disturbance_Nm")
"""What the loop comparison reports per run: tracking errors, gas, the wheel, and the rms
of the Kalman filter's disturbance states (force, torque): what the filter has to
explain beyond its model (floor push and model error), the metric most directly set
by the model the tracker is given."""


NO_DISTURBANCE = {"observer": {"estimate_disturbance": False}, "controller": {"disturbance_feedforward": False}}
"""``--no-disturbance``: the tracker without the Kalman filter's disturbance states and
their feed-forward, so that nothing but its model explains the thrusters' wrench (the
default tracker's disturbance states absorb most of a model's error)."""


def case_file(case: str, folder: Path) -> str:
    """``case`` as ``resolve_config`` takes it: ``circleP`` is the built-in circle (radius
    0.5 m, 40 states) flown in ``P`` s with the heading along the track (the built-in
    one takes 200 s at a constant heading), written to ``folder``; any other name as is."""
    if not (case.startswith("circle") and case[len("circle"):].replace(".", "", 1).isdigit()):
        return case
    from flatfloor.planning.waypoints import circle

    w = circle(period=float(case[len("circle"):]), heading="tangent")
    keys = ("x", "y", "theta", "xdot", "ydot", "thetadot", "omega_rw")
    path = folder / f"{case}.yaml"
    path.write_text(yaml.safe_dump({"scenario": case, "description": f"circle r 0.5 m in {case[6:]} s, heading tangent",
                                    "waypoints": [{"t": float(t), **{k: float(v) for k, v in zip(keys, x)}}
                                                  for t, x in zip(w.times, w.states)]}, sort_keys=False))
    return str(path)


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def closed_loop(seed: int, case: str, model, allocator: str, run_seed: int = 0, controller: str = "tvlqr",
                preset: str | None = None, extra: dict | None = None) -> dict:
    """Track ``case`` on hardware seed ``seed`` (the drawn instance) with run seed
    ``run_seed`` (sensor and pulse noise: another realisation on the same instance) and
    the default tracker built on ``model`` (None: the nominal file), its allocator
    ``allocator`` (``auto``: the default tracker's own) and controller ``controller``
    (or the tracker of ``preset``, e.g. ``paper``), and the config overrides ``extra``
    (e.g. :data:`NO_DISTURBANCE`); the metrics of :data:`LOOP_METRICS` and the run's status."""
    from flatfloor.experiments.run import run_experiment
    from flatfloor.system.config import resolve_config

    overrides: dict = {"reality": {"preset": "hardware", "seed": seed}, "seed": run_seed}
    if allocator != "auto":
        overrides["allocator"] = {"name": allocator}
    if controller != "tvlqr":
        overrides["controller"] = {"name": controller}
    config = resolve_config(case, preset=preset, overrides=_merge(overrides, extra or {}))
    res = run_experiment(config, None, figures=False, model=model)
    m = res.metrics
    d = np.asarray(res.loop.series["disturbance_est"], dtype=float)
    d = d[np.all(np.isfinite(d), axis=1)]
    return {"e_xy_cm": 100 * m["e_xy"], "e_theta_deg": m["e_theta_deg"], "firings_per_s": m["firings_per_s"],
            "impulse_Ns": m["impulse_Ns"], "wheel_momentum_rms_Nms": m["wheel_momentum_rms_Nms"],
            "disturbance_N": float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))) if d.size else float("nan"),
            "disturbance_Nm": float(np.sqrt(np.mean(d[:, 2] ** 2))) if d.size else float("nan"), "status": m["status"]}


def paired(a: list[float], b: list[float]) -> tuple[float, float]:
    """Mean and standard error of the paired differences ``b - a`` (same run seeds)."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    return float(np.mean(d)), float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size > 1 else float("nan")


def loop_report(seed: int, case: str, results: dict[str, list[dict]]) -> list[str]:
    """Lines comparing the files on one instance and case: per metric the mean over the
    run seeds per file, the paired difference (identified - nominal, true - nominal)
    with its standard error (``*`` marks a difference beyond two standard errors), and
    how far the identified file's runs are from the true file's against the nominal's."""
    lines = [f"  {case} on hardware seed {seed}, {len(results['nominal'])} run seeds: mean per file; "
             "paired difference vs nominal (+- s.e.)"]
    for k in LOOP_METRICS:
        cells = []
        for label in ("nominal", "identified", "true"):
            vals = [r[k] for r in results[label]]
            cell = f"{label} {np.mean(vals):.4g}"
            if label != "nominal":
                mu, se = paired([r[k] for r in results["nominal"]], vals)
                cell += f" ({mu:+.3g} +- {se:.2g}{' *' if abs(mu) > 2 * se else ''})"
            cells.append(cell)
        # does the identified file make the loop behave like the true one? the runs'
        # distance to the true file's, against the nominal file's (same run seeds)
        far = np.mean([abs(a[k] - b[k]) for a, b in zip(results["nominal"], results["true"])])
        near = np.mean([abs(a[k] - b[k]) for a, b in zip(results["identified"], results["true"])])
        cells.append(f"|identified - true| / |nominal - true| {near / far:.2f}" if far > 0 else "")
        lines.append(f"    {k:<24} " + "; ".join(cells))
    return lines


def main(argv: list[str]) -> int:
    seeds = [int(s) for s in _arg(argv, "seeds", "5,6").split(",")]
    folder = Path(_arg(argv, "dir", "/tmp/flatfloor-bench-identify"))
    folder.mkdir(parents=True, exist_ok=True)
    cases = [case_file(c, folder) for c in _arg(argv, "case", "semicircle").split(",")]
    loop_overrides = NO_DISTURBANCE if "--no-disturbance" in argv else None
    allocator = _arg(argv, "allocator", "auto")
    runs = int(_arg(argv, "runs", "1"))
    controller = _arg(argv, "controller", "tvlqr")
    preset = _arg(argv, "preset", "") or None
    pinned = _arg(argv, "run-seed", "")  # not ``run_seed``: the loop below has its own run seeds
    status = 0
    zs: dict[str, list[float]] = {}
    for seed in seeds:
        run = excitation_run(seed, folder, int(pinned) if pinned else None)
        e, extra, r, nominal = errors(run)
        print(f"hardware seed {seed} ({run}):")
        for k, target in TARGETS.items():
            ok = e[k] <= target
            status |= 0 if ok else 1
            print(f"  {k:<14} {e[k]:9.3f}   target <= {target:g}   {'ok' if ok else 'MISSED'}")
        print(f"  cpu_s {extra['cpu_s']:.1f}; " + "; ".join(
            f"{k} {v[0]:.4g} (true {v[1]:.4g})" for k, v in extra.items() if k not in ("cpu_s", "z", "thrust_%")))
        err_pct, sig_pct = extra["thrust_%"]
        print("  thrust error % " + " ".join(f"{v:+.2f}" for v in err_pct)
              + "; 1-sigma % " + " ".join(f"{v:.2f}" for v in sig_pct))
        for k, v in extra["z"].items():
            zs.setdefault(k, []).extend(np.asarray(v, dtype=float).tolist())
        if "--loop" in argv:
            from flatfloor.identification.output import write_platform
            from flatfloor.model.platform import Platform

            ident = Platform.load(write_platform(r, nominal, folder / f"identified_hw{seed}.yaml"))
            truth = Platform.load(run / "truth" / "platform.yaml")
            for case in cases:
                results: dict[str, list[dict]] = {"nominal": [], "identified": [], "true": []}
                for run_seed in range(runs):
                    for label, model in (("nominal", None), ("identified", ident), ("true", truth)):
                        m = closed_loop(seed, case, model, allocator, run_seed, controller, preset, loop_overrides)
                        results[label].append(m)
                        print(f"  {case} on hardware seed {seed}, run seed {run_seed}, {preset or controller}, allocator "
                              f"{allocator}, tracker on the {label} file: "
                              + ", ".join(f"{k} {m[k]:.4g}" for k in LOOP_METRICS) + f", status {m['status']}")
                print("\n".join(loop_report(seed, case, results)))
                sys.stdout.flush()
    print(f"printed 1-sigma against the errors, z = error / sigma over seeds {seeds} (rms 1: honest): "
          + "; ".join(f"{k} rms {math.sqrt(float(np.mean(np.square(v)))):.2f} (n {len(v)})" for k, v in zs.items()))
    return status
