"""A run on the hardware reality against the same run on the ideal one: the paper's
200 s circle on the default map (``--quick``: the 40 s line, two repeats), default
preset, same plan. Target (issue 11): the
hardware run is >= 100x real time. Medians over repeats, interleaved (ideal, hardware,
ideal, ...) so a shared machine's load hits both alike; the ratio is the figure to
compare between machines. Each is timed in wall and in CPU time, the loop's thread's
(``time.thread_time``: the steadier figure on a machine shared with other jobs, near an
idle machine's wall time; the target is judged on it; the process's CPU time would also
count BLAS worker threads still spinning after the controller's set-up, which on the
40 s line is a third of the loop's), in a fresh process.
``FLATFLOOR_OTHER_SRC`` names another source tree to time in the same rounds (e.g. the
code before a change: ``git archive <commit> src | tar -x -C DIR``, then ``DIR/src``),
``--rounds=N`` the rounds (default 1).

    python -m benchmarks reality [--quick] [--rounds=N]

``--budget`` instead prints the wheel's momentum budget on the hardware reality: along
each hardware case's plan (reality seeds 0-9, the true floor), the floor's own torque
impulse (three pads on a curved floor) and the impulse of its push times the drawn
centre of mass's lever (the torque left when thrusters hold the platform against the
push), against the wheel's momentum range ``I_w max_speed`` (docs/reality.md).

    python -m benchmarks reality --budget

``--printed-model`` runs the ``paper`` preset on the hardware reality (reality seeds 0, 1:
the development seeds; line and semicircle) with its TVLQR gains designed on each of the
two models (``controller.design_model``): the rigid-body model and the paper's printed
eq. (3) (the wheel torque on ``thetaddot`` as ``-1/I_w``, a zero ``omega_rw`` row), which
the shipped preset uses (docs/reality.md, "The paper's controller").

    python -m benchmarks reality --printed-model

``--gap`` measures, with the shipped ``paper`` preset, what two candidate reasons for the
semicircle's gap give (docs/reality.md, "What remains out of band"): the hardware reality
as shipped, with the wheel in DFKI's 100-600 rpm window (``reality.wheel_speed_window``
26.18 rad/s each way from its start; off in the preset), and with the true floor's relief
doubled (``reality.floor_scale`` 3.4, twice ESA's stated bound). Diagnostics, not presets.

    python -m benchmarks reality --gap [--seeds=0,1]

``--semicircle-start`` runs the same preset on the four halves of the circle (start angles
0, 90, 180, 270 deg, counter-clockwise; the hardware case is the 90 deg one, through the
minimum near (0, 2) half way), and ``--heading`` the hardware semicircle with the heading
held constant (shipped) and turning with the tangent (180 deg over the run), each without
and with the wheel window (and first the simulated circles, ideal reality, with either
heading): how much of the semicircle's gap is where and how our assumed
semicircle runs. ``--seeds=`` (default 0,1, the development seeds) picks the reality seeds.

    python -m benchmarks reality --semicircle-start [--seeds=0,1]
    python -m benchmarks reality --heading [--seeds=2,3,...]

``--momentum`` measures where the paper preset's wheel momentum comes from on the hardware
reality (docs/reality.md, "Where the wheel's momentum comes from"): along each run, the
change of the platform's total angular momentum about its centre of mass (the wheel's
momentum when the heading is held) split into the external torques that make it: the
floor's own torque (three pads on a curved floor), the thrusters' torque as the model
sees it (nominal force vectors about the marker), the lever of the true centre of mass
on the true thrust (``-c x F``: the thrusters hold the platform against the push through
the marker, not through the centre of mass), the true force vectors' own error (thrust
magnitude and direction), the valves' timing (each opening's impulse beyond its on-time)
and the rest (pulse noise, blowdown, the log's sampling;
``flatfloor.sim.reality.momentum``), with the wheel's peak each way; then the same runs with the effects off one
at a time (centre-of-mass offset, thrust-vector errors, valve timing, wheel friction), all
thrust-side torques off, and all of them doubled (unsourced: a diagnostic). The draw order is
unchanged by a zero sigma, so every other drawn effect is the same in each variant.

    python -m benchmarks reality --momentum [--seeds=2,3,...] [--cases=line_map,semicircle_map] [--variants=shipped,...]

``--coupling`` runs the ``paper`` preset as designed and with its wheel row's gains on
position and velocity (``x, y, xdot, ydot``) set to zero after the design (a diagnostic of
why paper runs diverge, docs/reality.md; not a preset): on eq. (3) the heading is almost
free to turn, so the TVLQR turns the platform to steer the along-track thrust and the
wheel's torque follows the position errors. It also prints, per run, when the heading error
first passed 90 deg and when the wheel first reached its limit.

    python -m benchmarks reality --coupling [--seeds=...] [--cases=line_map,circle_map]
"""

from __future__ import annotations

import statistics

from benchmarks._timing import loop_timer
from flatfloor.experiments import run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints

TARGET = 100.0


def budget() -> int:
    """The wheel's momentum budget (module docstring)."""
    import numpy as np

    from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config

    for case in HARDWARE_CASES:
        rows = []
        traj = None
        for seed in range(10):
            config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed})
            setup = build_setup(config)
            if traj is None:
                traj = plan_waypoints(setup)[0].trajectory
            t = np.linspace(traj.t0, traj.tf, 4001)
            x, _ = traj.sample(t)
            true = setup.reality
            w = true.floor.wrench(x, true.platform)
            dt = t[1] - t[0]
            impulse = w[:, :2].sum(axis=0) * dt
            cx, cy = true.platform.center_of_mass
            theta = x[:, 2]
            lever = (np.cos(theta) * cx - np.sin(theta) * cy) * w[:, 1] - (np.sin(theta) * cx + np.cos(theta) * cy) * w[:, 0]
            own = w[:, 2] - lever  # Floor.wrench's moment is about the marker, the push through the CoM
            rows.append((float(own.sum() * dt), float(lever.sum() * dt), float(np.hypot(*impulse))))
        capacity = setup.platform.wheel.inertia * setup.platform.wheel.max_speed
        a = np.array(rows)
        print(f"  {case.name:<15} push impulse {np.median(a[:, 2]):5.1f} N s; floor torque impulse "
              f"{np.median(np.abs(a[:, 0])):.2f} N m s (median |.|, seeds 0-9: {np.round(a[:, 0], 2).tolist()}); "
              f"CoM lever x push {np.median(np.abs(a[:, 1])):.2f} N m s ({np.round(a[:, 1], 2).tolist()}); "
              f"sum {np.median(np.abs(a[:, 0] + a[:, 1])):.2f} N m s ({np.round(a[:, 0] + a[:, 1], 2).tolist()}); "
              f"wheel range {capacity:.2f} N m s each way")
    return 0


def printed_model() -> int:
    """The paper preset with its TVLQR on the rigid-body model and on eq. (3) (module docstring)."""
    from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config

    keys = ("e_xy", "e_theta_deg", "firings_per_s", "wheel_speed_peak_frac", "wheel_saturated_s")
    for case in HARDWARE_CASES[:2]:
        plan = None
        for seed in (0, 1):
            for model in ("rigid_body", "printed"):
                config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed})
                config["controller"]["design_model"] = model
                if plan is None:
                    plan, _ = plan_waypoints(build_setup(config))
                m = run_experiment(config, None, plan=plan, figures=False).metrics
                cells = " ".join(f"{k} {m[k]:.3g}" for k in keys)
                print(f"  {case.name:<15} reality seed {seed}, TVLQR on {model:<10}: {cells}", flush=True)
    return 0


_GAP_KEYS = ("e_xy", "e_theta_deg", "firings_per_s", "wheel_saturated_high_s", "wheel_saturated_low_s",
             "limit_cycle_amplitude_deg", "limit_cycle_period_s", "loops", "duration_s")


def _cells(m: dict) -> str:
    return " ".join(f"{k} {m[k]:.3g}" if isinstance(m[k], (int, float)) else f"{k} -" for k in _GAP_KEYS)


WINDOW_SPEED = 26.18
"""rad/s each way: DFKI's REACSA model keeps this wheel between 100 and 600 rpm one way and
starts it at 350 rpm (``mimpc`` ``reacsa_constants``, ``examples/esa_reacsa/main.cpp``)."""


def _seeds(argv: list[str]) -> tuple[int, ...]:
    """``--seeds=2,3,4`` (default 0,1: the development seeds)."""
    given = [a.split("=", 1)[1] for a in argv if a.startswith("--seeds=")]
    return tuple(int(s) for s in given[-1].split(",")) if given else (0, 1)


def gap(seeds: tuple[int, ...]) -> int:
    """The wheel window and the floor's size (module docstring)."""
    from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config

    variants = {"shipped": {}, f"window {WINDOW_SPEED}": {"wheel_speed_window": WINDOW_SPEED},
                "floor x2": {"floor_scale": 3.4}}
    for case in HARDWARE_CASES:
        for seed in seeds:
            for name, reality in variants.items():
                config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed, **reality})
                m = run_experiment(config, None, figures=False).metrics
                print(f"  {case.name:<15} reality seed {seed}, {name:<10}: {m['status']:<8} {_cells(m)}", flush=True)
    return 0


def semicircle_start(seeds: tuple[int, ...]) -> int:
    """The paper preset on the four halves of the circle (module docstring)."""
    import math

    from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config
    from flatfloor.planning.waypoints import semicircle

    case = next(c for c in HARDWARE_CASES if c.scenario == "semicircle")
    for degrees in (0, 90, 180, 270):
        waypoints = semicircle(start_angle=math.radians(degrees)).to_dict()["waypoints"]
        for seed in seeds:
            config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed})
            config["waypoints"] = waypoints
            m = run_experiment(config, None, figures=False).metrics
            print(f"  semicircle from {degrees:>3} deg, reality seed {seed}: {_cells(m)}", flush=True)
    return 0


def heading(seeds: tuple[int, ...]) -> int:
    """The hardware semicircle with a constant and a tangent heading, without and with the
    wheel window (module docstring)."""
    import math

    from flatfloor.experiments.reproduce import CASES, HARDWARE_CASES, case_config
    from flatfloor.planning.waypoints import circle, semicircle

    for name in ("circle_flat", "circle_map"):  # the simulated columns, ideal reality: does a turning heading
        sim = next(c for c in CASES if c.name == name)  # bring the paper's 4.5 deg on the flat floor?
        for kind in ("constant", "tangent"):
            config = case_config(sim, "paper", 0, None)
            config["waypoints"] = circle(heading=kind).to_dict()["waypoints"]  # type: ignore[arg-type]
            m = run_experiment(config, None, figures=False).metrics
            print(f"  {name}, ideal reality, heading {kind:<8}: e_xy {m['e_xy']:.4f} e_theta_deg "
                  f"{m['e_theta_deg']:.2f}", flush=True)
    case = next(c for c in HARDWARE_CASES if c.scenario == "semicircle")
    for kind in ("constant", "tangent"):
        waypoints = semicircle(start_angle=math.radians(case.start_angle_deg or 0.0),
                               heading=kind).to_dict()["waypoints"]  # type: ignore[arg-type]
        for window in (0.0, WINDOW_SPEED):
            for seed in seeds:
                config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed,
                                                        "wheel_speed_window": window})
                config["waypoints"] = waypoints
                m = run_experiment(config, None, figures=False).metrics
                print(f"  semicircle, heading {kind:<8}, wheel window {window:5.2f}, reality seed {seed}: "
                      f"{_cells(m)}", flush=True)
    return 0


_NO_VALVE_TIMING = {"open_delay": 0.0, "close_delay": 0.0, "rise_time": 0.0, "fall_time": 0.0}

MOMENTUM_VARIANTS: dict[str, dict] = {
    "shipped": {},
    "no CoM offset": {"com_offset_sigma": 0.0},
    "no thrust-vector errors": {"thrust_error_sigma": 0.0, "direction_error_deg": 0.0},
    "no valve timing": _NO_VALVE_TIMING,
    "no wheel friction": {"wheel_viscous": 0.0, "wheel_coulomb": 0.0},
    "floor torque only": {"com_offset_sigma": 0.0, "thrust_error_sigma": 0.0, "direction_error_deg": 0.0,
                          **_NO_VALVE_TIMING},
    "thrust side x2 (unsourced)": {"com_offset_sigma": 0.04, "thrust_error_sigma": 0.10, "direction_error_deg": 4.0,
                                   "valve_spread": 0.6},
}
"""The variants of ``--momentum``: each knock-out sets one effect's size to zero (the draw
order is unchanged, so the other effects are drawn the same); "floor torque only" sets all
the thrust-side torques to zero; the last doubles them (the CoM sigma, the thrust spread
and misalignment, the valves' timing spread: beyond any size sourced here, a diagnostic of
the torque budget both-ends saturation would need, not a reality)."""


def _cases(argv: list[str]):
    from flatfloor.experiments.reproduce import HARDWARE_CASES

    given = [a.split("=", 1)[1] for a in argv if a.startswith("--cases=")]
    names = given[-1].split(",") if given else [c.name for c in HARDWARE_CASES]
    return [c for c in HARDWARE_CASES if c.name in names]


def momentum(argv: list[str]) -> int:
    """The wheel's momentum by cause, and with each effect off (module docstring)."""
    from flatfloor.experiments.reproduce import case_config
    from flatfloor.sim.reality.momentum import momentum_split

    given = [a.split("=", 1)[1] for a in argv if a.startswith("--variants=")]
    names = given[-1].split(",") if given else list(MOMENTUM_VARIANTS)
    unknown = sorted(set(names) - set(MOMENTUM_VARIANTS))
    if unknown:
        print(f"unknown variant(s) {unknown}; known: {list(MOMENTUM_VARIANTS)}")
        return 2
    for case in _cases(argv):
        plan = None
        for seed in _seeds(argv):
            for name in names:
                reality = MOMENTUM_VARIANTS[name]
                config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed, **reality})
                setup = build_setup(config)
                if plan is None:
                    plan, _ = plan_waypoints(setup)
                result = run_experiment(config, None, plan=plan, figures=False)
                split = momentum_split(result.loop.series, setup.reality.platform, setup.platform)
                m = result.metrics
                cap = split.pop("capacity")
                body = split.pop("body_peak")
                cells = " ".join(f"{k} {v:+.2f}" for k, v in split.items() if not k.startswith("wheel_"))
                print(f"  {case.name:<15} seed {seed:>2} {name:<26} {m['status']:<8} e_xy {m['e_xy']:.3f} "
                      f"e_theta {m['e_theta_deg']:5.1f} wheel {split['wheel_min'] / cap:+.2f}..{split['wheel_max'] / cap:+.2f} "
                      f"of range, body |I thetadot| peak {body / cap:.2f} of it, at +/- limit "
                      f"{m['wheel_saturated_high_s']:.1f}/{m['wheel_saturated_low_s']:.1f} s; "
                      f"N m s: {cells}", flush=True)
    return 0


def coupling(argv: list[str]) -> int:
    """The paper preset with and without its wheel row's position coupling (module docstring)."""
    import numpy as np

    from flatfloor.experiments.reproduce import case_config
    from flatfloor.system.registry import build_component

    for case in _cases(argv):
        plan = None
        for seed in _seeds(argv):
            config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed})
            setup = build_setup(config)
            if plan is None:
                plan, _ = plan_waypoints(setup)
            for mode in ("as designed", "wheel row decoupled"):
                controller = build_component("controller", config["controller"], setup.context)
                controller.reset(plan.trajectory)
                gains = controller.gains
                if mode != "as designed":
                    gains[:, 0, [0, 1, 3, 4]] = 0.0
                result = run_experiment(config, None, plan=plan, controller=controller, figures=False)
                m, s = result.metrics, result.loop.series
                x, x_ref, t = s["x_true"], s["x_ref"], s["t"]
                past = np.flatnonzero(np.abs(x[:, 2] - x_ref[:, 2]) > np.pi / 2)
                limit = np.flatnonzero(np.abs(x[:, 6]) >= 0.999 * setup.reality.platform.wheel.max_speed)
                wheel_row = np.abs(gains[:, 0, :]).max(axis=0)
                first_past = f"{t[past[0]]:.1f} s" if past.size else "-"
                first_limit = f"{t[limit[0]]:.1f} s" if limit.size else "-"
                print(f"  {case.name:<15} seed {seed:>2} {mode:<20} {m['status']:<8} e_xy {m['e_xy']:.3f} "
                      f"e_theta {m['e_theta_deg']:5.1f} at +/- limit {m['wheel_saturated_high_s']:.1f}/"
                      f"{m['wheel_saturated_low_s']:.1f} s; |heading error| > 90 deg from "
                      f"{first_past}, wheel at its limit from "
                      f"{first_limit}; end {t[-1]:.1f} s "
                      f"({m['status_reason'] or 'ok'}); wheel row max |K| on y {wheel_row[1]:.2f} N m/m, "
                      f"ydot {wheel_row[4]:.2f} N m s/m, theta {wheel_row[2]:.2f} N m/rad", flush=True)
    return 0


_CHILD = loop_timer("thread_time") + """scenario, repeats = sys.argv[1], int(sys.argv[2])
base = resolve_config(scenario, preset="default", overrides={"floor": "default"})
plan, _ = R.plan_waypoints(R.build_setup(base))
configs = {"ideal": base,
           "hardware": resolve_config(scenario, preset="default",
                                      overrides={"floor": "default", "reality": {"preset": "hardware", "seed": 0}})}
for cfg in configs.values():  # compile and warm up once
    run_experiment(cfg, None, plan=plan, figures=False)
out = {name: {"wall": [], "cpu": []} for name in configs}
duration = 0.0
for _ in range(repeats):
    for name, cfg in configs.items():
        times.clear()
        duration = run_experiment(cfg, None, plan=plan, figures=False).metrics["duration_s"]
        out[name]["wall"].append(times[0][0])
        out[name]["cpu"].append(times[0][1])
print(json.dumps({"duration": duration, **{name: {k: statistics.median(v) for k, v in d.items()} for name, d in out.items()}}))
"""


def main(argv: list[str]) -> int:
    if "--budget" in argv:
        return budget()
    if "--printed-model" in argv:
        return printed_model()
    if "--gap" in argv:
        return gap(_seeds(argv))
    if "--semicircle-start" in argv:
        return semicircle_start(_seeds(argv))
    if "--heading" in argv:
        return heading(_seeds(argv))
    if "--momentum" in argv:
        return momentum(argv)
    if "--coupling" in argv:
        return coupling(argv)
    quick = "--quick" in argv
    repeats, scenario = (2, "line") if quick else (5, "circle")
    return speed(argv, scenario, repeats)


def speed(argv: list[str], scenario: str, repeats: int) -> int:
    """The ideal and the hardware run's loop speed (module docstring)."""
    import os
    from pathlib import Path

    from benchmarks._timing import alternating

    trees = {"this tree": Path(__file__).resolve().parents[1] / "src"}
    other = os.environ.get("FLATFLOOR_OTHER_SRC")
    if other:
        trees["other"] = Path(other)
    rounds = next((int(a.split("=", 1)[1]) for a in argv if a.startswith("--rounds=")), 1)
    rows = alternating(trees, _CHILD, rounds, scenario, str(repeats))
    summary: dict[str, dict[str, tuple[float, float]]] = {}
    for tree, runs in rows.items():
        duration = runs[0]["duration"]
        summary[tree] = {}
        for name in ("ideal", "hardware"):
            wall = statistics.median(r[name]["wall"] for r in runs)
            cpu = statistics.median(r[name]["cpu"] for r in runs)
            summary[tree][name] = (duration / wall, duration / cpu)
            print(f"  {tree}, {name:>8} reality: loop median {wall:.2f} s wall = {duration / wall:.0f}x real time, "
                  f"{cpu:.2f} s CPU = {duration / cpu:.0f}x ({duration:.0f} s {scenario})")
        (iw, ic), (hw, hc) = summary[tree]["ideal"], summary[tree]["hardware"]
        print(f"  {tree}, hardware / ideal speed: wall {hw / iw:.2f}, CPU {hc / ic:.2f}")
    if "other" in summary:
        (hw, hc), (ow, oc) = summary["this tree"]["hardware"], summary["other"]["hardware"]
        print(f"  hardware run, this tree / other ({other}) time: wall {ow / hw:.2f}, CPU {oc / hc:.2f} (below 1: faster)")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    # CPU time is the steady figure on a shared machine (near an idle machine's wall time)
    met = summary["this tree"]["hardware"][1] >= TARGET
    print(f"target hardware reality >= {TARGET:.0f}x real time (CPU time): {'met' if met else 'NOT met'}")
    return 0 if met else 1
