"""A run on the hardware reality against the same run on the ideal one: the paper's
200 s circle on the default map (``--quick``: the 40 s line, two repeats), default
preset, same plan. Target (issue 11): the
hardware run is >= 100x real time. Medians over repeats, interleaved (ideal, hardware,
ideal, ...) so a shared machine's load hits both alike; the ratio is the figure to
compare between machines.

    python -m benchmarks reality [--quick]

``--budget`` instead prints the wheel's momentum budget on the hardware reality: along
each hardware case's plan (reality seeds 0-9, the true floor), the floor's own torque
impulse (three pads on a curved floor) and the impulse of its push times the drawn
centre of mass's lever (the torque left when thrusters hold the platform against the
push), against the wheel's momentum range ``I_w max_speed`` (docs/reality.md).

    python -m benchmarks reality --budget

``--printed-model`` runs the ``paper`` preset on the hardware reality (reality seeds 0, 1;
line and semicircle) twice: as shipped (TVLQR on the rigid-body model) and with its gains
computed on the paper's printed eq. (3) instead (the wheel torque on ``thetaddot`` as
``-1/I_w``, a zero ``omega_rw`` row), the model error of the paper's own controller. It
sets the controller's gains from outside (no option for it: ``control/tvlqr.py``), so it
is a diagnostic, not a preset.

    python -m benchmarks reality --printed-model
"""

from __future__ import annotations

import statistics

from flatfloor.experiments import resolve_config, run_experiment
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


def _printed_model_gains(controller, platform):
    """Replace ``controller``'s gains (reset on a plan) by the ones eq. (3) gives: the
    same weights and Riccati recursion on the printed model, ``omega_rw`` (uncontrollable
    there) left out with zero gain."""
    import numpy as np
    import scipy.linalg

    from flatfloor.control.tvlqr import discretize_zoh_batch, riccati_backward

    a, b = platform.jacobians_along(controller._x_ref, controller._u_ref)
    a, b = a.copy(), b.copy()
    b[:, 5, 0] = -1.0 / platform.wheel.inertia
    a[:, 6, :] = 0.0
    b[:, 6, :] = 0.0
    a_d, b_d = discretize_zoh_batch(a, b, controller._period)
    keep = np.arange(6)
    q = controller._q[np.ix_(keep, keep)]
    a_d, b_d = a_d[:, keep][:, :, keep], b_d[:, keep]
    p_final = scipy.linalg.solve_discrete_are(a_d[-1], b_d[-1], q, controller._r)
    gains = np.zeros_like(controller._gains)
    gains[:, :, :6] = riccati_backward(a_d, b_d, q, controller._r, p_final)
    controller._gains = gains


def printed_model() -> int:
    """The paper preset with its TVLQR on the rigid-body model and on eq. (3) (module docstring)."""
    from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config
    from flatfloor.system.registry import build_component

    keys = ("e_xy", "e_theta_deg", "firings_per_s", "wheel_speed_peak_frac", "wheel_saturated_s")
    for case in HARDWARE_CASES[:2]:
        plan = None
        for seed in (0, 1):
            config = case_config(case, "paper", 0, {"preset": "hardware", "seed": seed})
            setup = build_setup(config)
            if plan is None:
                plan, _ = plan_waypoints(setup)
            for model in ("rigid body", "eq. (3)"):
                controller = build_component("controller", config["controller"], setup.context)
                controller.reset(plan.trajectory)
                if model != "rigid body":
                    _printed_model_gains(controller, setup.platform)
                m = run_experiment(config, None, plan=plan, controller=controller, figures=False).metrics
                cells = " ".join(f"{k} {m[k]:.3g}" for k in keys)
                print(f"  {case.name:<15} reality seed {seed}, TVLQR on {model:<10}: {cells}", flush=True)
    return 0


def main(argv: list[str]) -> int:
    if "--budget" in argv:
        return budget()
    if "--printed-model" in argv:
        return printed_model()
    quick = "--quick" in argv
    repeats, scenario = (2, "line") if quick else (5, "circle")
    base = resolve_config(scenario, preset="default", overrides={"floor": "default"})
    plan, _ = plan_waypoints(build_setup(base))
    configs = {
        "ideal": base,
        "hardware": resolve_config(scenario, preset="default",
                                   overrides={"floor": "default", "reality": {"preset": "hardware", "seed": 0}}),
    }
    for cfg in configs.values():  # compile and warm up once
        run_experiment(cfg, None, plan=plan, figures=False)
    walls: dict[str, list[float]] = {name: [] for name in configs}
    duration = 0.0
    for _ in range(repeats):
        for name, cfg in configs.items():
            m = run_experiment(cfg, None, plan=plan, figures=False).metrics
            walls[name].append(m["wall_s"])
            duration = m["duration_s"]
    rates = {name: duration / statistics.median(w) for name, w in walls.items()}
    for name, rate in rates.items():
        print(f"  {name:>8} reality: loop median {statistics.median(walls[name]):.2f} s for {duration:.0f} s "
              f"= {rate:.0f}x real time")
    print(f"  hardware / ideal speed: {rates['hardware'] / rates['ideal']:.2f}")
    met = rates["hardware"] >= TARGET
    print(f"target hardware reality >= {TARGET:.0f}x real time: {'met' if met else 'NOT met'}")
    return 0 if met else 1
