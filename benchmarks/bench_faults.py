"""Thruster faults on the paper's 200 s circle (default preset with its fault detector,
default map): detection delay, isolation (right thruster and mode), tracking after the
reconfiguration, status; and false alarms on fault-free runs over seeds and floors.

``python -m benchmarks faults`` (``--quick``: fewer cases; ``--faults-only`` /
``--free-only``: one part; ``--cases=A:B``: fault cases A to B-1; ``--hardware``: on the
hardware-like reality, platform drawn with reality seed ``100 +`` the case's seed, none of
which the detector was designed on; ``--stuck-closed``: instead, every thruster stuck
closed at t = 60 s, seeds 10-17 (20-27 with ``--hardware``; ``--seeds=B``: B to B + 7); ``--health-check=S[,P]``: the
modulator's health-check test pulses every ``S`` s of idleness, ``P`` s long; ``--floor-bound=S``: for each
fault-free run without health checks also the fewest openings per second that open every valve once
per ``S`` s given that run's own, :func:`_test_floor`). The cases are spread over
thrusters, times and seeds; targets (issue 12): a stuck-closed thruster detected within
5 s and e_xy <= 1 cm with status ok; a stuck-open one detected within 5 s and either
e_xy <= 5 cm or a safe stop on the floor; no false alarm. For a stuck-closed or weak
thruster the delay is also given from its first command after the fault: before that
no detector can see it.
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints
from flatfloor.system.metrics import tracking_errors

FAULT_CASES = [
    # (faults [(thruster, mode, t, scale)], seed)
    ([("T2", "stuck_closed", 60.0, None)], 0),
    ([("T5", "stuck_closed", 60.0, None)], 1),
    ([("T7", "stuck_closed", 95.0, None)], 2),
    ([("T1", "stuck_open", 60.0, None)], 0),
    ([("T4", "stuck_open", 60.0, None)], 3),
    ([("T6", "stuck_open", 120.0, None)], 1),
    ([("T0", "weak", 60.0, 0.5)], 2),
    ([("T3", "weak", 80.0, 0.6)], 3),
    # T2 stuck open with its counter-facing partner T3 already dead: uncounterable with margin.
    ([("T3", "stuck_closed", 60.0, None), ("T2", "stuck_open", 61.0, None)], 4),
]
FREE_CASES = [(seed, floor) for floor in ("default", "flat") for seed in (0, 1, 2, 3)]


def _stuck_closed_cases(hardware: bool, argv: list[str]) -> list:
    """Each thruster stuck closed at t = 60 s, each on its own seed (none used in tuning):
    seeds 10-17 (20-27 on the hardware reality), or ``B`` to ``B + 7`` with ``--seeds=B``."""
    base = 20 if hardware else 10
    for arg in argv:
        if arg.startswith("--seeds="):
            base = int(arg[len("--seeds="):])
    return [([(f"T{i}", "stuck_closed", 60.0, None)], base + i) for i in range(8)]


def _health_check(argv: list[str]) -> dict:
    for arg in argv:
        if arg.startswith("--health-check="):
            interval, _, pulse = arg[len("--health-check="):].partition(",")
            return {"modulator": {"health_check_s": float(interval),
                                  "health_check_pulse_s": float(pulse) if pulse else None}}
    return {}


def _fault(thruster, mode, t, scale=None):
    out = {"t": t, "thruster": thruster, "mode": mode}
    if scale is not None:
        out["scale"] = scale
    return out


def _reality(argv: list[str], seed: int) -> dict:
    return {"reality": {"preset": "hardware", "seed": 100 + seed}} if "--hardware" in argv else {}


WEAK_CASES = [(f"T{i}", 0.5 + 0.1 * (i % 4), 70 + i) for i in range(8)]
"""(thruster, scale, seed) of the ``--online`` weak cases, at t = 60 s on the circle."""


def _seeds(argv: list[str], default: int) -> int:
    for arg in argv:
        if arg.startswith("--seeds="):
            return int(arg[len("--seeds="):])
    return default


def _online_run(scenario: str, plan, seed: int, online: bool, faults: list | None = None):
    cfg = resolve_config(scenario, overrides={"seed": seed, "reality": {"preset": "hardware", "seed": 100 + seed},
                                              "detector": {"online_efficiency": online},
                                              **({"faults": faults} if faults else {})})
    return run_experiment(cfg, None, plan=plan, figures=False)


def _online(argv: list[str]) -> int:
    """``--online``: the module notes' comparison, one line per run pair (off | on)."""
    base_seed = _seeds(argv, 60)
    print("detector.online_efficiency off | on, hardware reality (reality seed 100 + seed), default map")
    print(f"  {'scenario':<10} {'seed':>4}  {'e_xy cm':>13} {'e_theta deg':>13} {'firings/s':>11} {'false al.':>9} "
          f"{'reconf.':>7}")
    sums: dict = {}
    for scenario in () if "--faults-only" in argv else ("circle", "line", "semicircle"):
        plan = plan_waypoints(build_setup(resolve_config(scenario)))[0]
        for seed in range(base_seed, base_seed + 4):
            ms, rs = [], []
            for online in (False, True):
                result = _online_run(scenario, plan, seed, online)
                ms.append(result.metrics)
                rs.append(result.loop.response.reconfigurations if result.loop.response else 0)
            for k, m in enumerate(ms):
                for key in ("e_xy", "e_theta_deg", "firings_per_s"):
                    sums.setdefault((scenario, key, k), []).append(m[key])
            print(f"  {scenario:<10} {seed:>4}  {ms[0]['e_xy'] * 100:>6.3f} {ms[1]['e_xy'] * 100:>6.3f} "
                  f"{ms[0]['e_theta_deg']:>6.3f} {ms[1]['e_theta_deg']:>6.3f} {ms[0]['firings_per_s']:>5.2f} "
                  f"{ms[1]['firings_per_s']:>5.2f} {ms[0]['false_alarms']:>4} {ms[1]['false_alarms']:>4} "
                  f"{rs[1]:>7}", flush=True)
    for scenario in sorted({key[0] for key in sums}, key=("circle", "line", "semicircle").index):
        med = {key: [float(np.median(sums[(scenario, key, k)])) for k in (0, 1)]
               for key in ("e_xy", "e_theta_deg", "firings_per_s")}
        print(f"  median {scenario:<10} e_xy {med['e_xy'][0] * 100:.3f} | {med['e_xy'][1] * 100:.3f} cm, e_theta "
              f"{med['e_theta_deg'][0]:.3f} | {med['e_theta_deg'][1]:.3f} deg, firings/s "
              f"{med['firings_per_s'][0]:.2f} | {med['firings_per_s'][1]:.2f}", flush=True)
    if "--free-only" in argv:
        return 0
    print("weak thrusters at t = 60 s on the circle: e_xy after the fault (cm), firings/s, detection (off | on)")
    plan = plan_waypoints(build_setup(resolve_config("circle")))[0]
    for thruster, scale, seed in WEAK_CASES:
        cols = []
        for online in (False, True):
            result = _online_run("circle", plan, seed, online, [_fault(thruster, "weak", 60.0, round(scale, 2))])
            m, s = result.metrics, result.loop.series
            after = s["t"] >= 60.0
            e_after = tracking_errors(s["t"][after], s["x_true"][after], s["x_ref"][after], 60.0,
                                      float(s["t"][-1]))["e_xy"]
            hits = [d for d in m["faults_detected"] if d["thruster"] == thruster and d["t_fault"] is not None]
            found = (f"{hits[0]['mode']} {hits[0]['scale'] or 0:.2f} +{hits[0]['delay_s']:.1f} s" if hits else "-")
            cols.append(f"{e_after * 100:6.3f} {m['firings_per_s']:5.2f} {found:<22} fa {m['false_alarms']}")
        print(f"  {thruster} weak {scale:.1f} seed {seed}:  {cols[0]} | {cols[1]}", flush=True)
    return 0


def main(argv: list[str]) -> int:
    quick = "--quick" in argv
    if "--online" in argv:
        return _online(argv)
    base = resolve_config("circle")
    plan = plan_waypoints(build_setup(base))[0]
    cases = FAULT_CASES[::3] if quick else FAULT_CASES
    for arg in argv:
        if arg.startswith("--cases="):
            lo, _, hi = arg[len("--cases="):].partition(":")
            cases = FAULT_CASES[int(lo or 0):int(hi) if hi else None]
    if "--stuck-closed" in argv:
        cases = _stuck_closed_cases("--hardware" in argv, argv)
    if "--free-only" in argv:
        cases = []
    where = "hardware reality, seed 100 + seed" if "--hardware" in argv else "ideal reality"
    check = _health_check(argv)
    if check:
        where += f", health checks {check['modulator']}"
    print(f"fault cases (circle, default map, default preset + detector, {where}):")
    print(f"  {'fault':<26} {'seed':>4} {'detected':<22} {'delay s':>7} {'from cmd s':>10} {'e_xy cm':>7} "
          f"{'firings/s':>9}  status")
    delays, firings = [], []
    for faults, seed in cases:
        cfg = resolve_config("circle", overrides={"seed": seed, "faults": [_fault(*f) for f in faults],
                                                  **_reality(argv, seed), **check})
        m = run_experiment(cfg, None, plan=plan, figures=False).metrics
        hits: dict = {}  # the first declaration of each fault (a weak one may be declared again, dead)
        for d in m["faults_detected"]:
            if d["t_fault"] is not None:
                hits.setdefault((d["thruster"], d["t_fault"]), d)
        firings.append(m["firings_per_s"])
        delays += [hits[(f[0], f[2])]["delay_s"] if (f[0], f[2]) in hits else float("inf") for f in faults]
        for j, (thruster, mode, t, scale) in enumerate(faults):
            d = hits.get((thruster, t))
            found = f"{d['thruster']} {d['mode']}" + (f" {d['scale']:.2f}" if d and d["scale"] else "") if d else "-"
            delay = f"{d['delay_s']:.2f}" if d else "-"
            cmd = f"{d['t_detected'] - d['t_first_command']:.2f}" if d and d["t_first_command"] is not None else "-"
            label = f"{thruster} {mode}" + (f" {scale:g}" if scale else "") + f" @ {t:g} s"
            tail = (f"{m['e_xy'] * 100:>7.2f} {m['firings_per_s']:>9.2f}  {m['status']} (false alarms "
                    f"{m['false_alarms']})" if j == len(faults) - 1 else "")
            print(f"  {label:<26} {seed:>4} {found:<22} {delay:>7} {cmd:>10} {tail}", flush=True)
        if m.get("safe_stop"):
            stop = m["safe_stop"]
            print(f"    safe stop from t = {stop['t_start']:.2f} s to {stop['t_end']:.2f} s: drift {stop['drift_m'] * 100:.1f} "
                  f"cm from the pose held, turn rate <= {stop['max_rate_deg_s']:.1f} deg/s", flush=True)
    if cases:
        print(f"  found within 5 s of the fault: {sum(d <= 5.0 for d in delays)} of {len(delays)}; "
              f"firings/s {min(firings):.2f}-{max(firings):.2f}", flush=True)
    if "--faults-only" in argv:
        return 0
    print("fault-free runs (false alarms):")
    total = 0
    bound = _bound_interval(argv)
    for seed, floor in (FREE_CASES[:2] if quick else FREE_CASES):
        cfg = resolve_config("circle", overrides={"seed": seed, "floor": floor, **_reality(argv, seed), **check})
        result = run_experiment(cfg, None, plan=plan, figures=False)
        m = result.metrics
        total += m["false_alarms"]
        extra = ""
        if bound and not check:  # the floor is of a run's own openings, without test pulses
            extra = f", test-pulse floor at {bound:g} s: {_test_floor(result.loop.series, bound):.2f}/s"
        print(f"  seed {seed} {floor:>7} floor: e_xy {m['e_xy'] * 100:.3f} cm, false alarms {m['false_alarms']}, "
              f"firings/s {m['firings_per_s']:.2f}, loop {m['wall_s']:.1f} s{extra}", flush=True)
    print(f"false alarms in total: {total}")
    return 0


def _bound_interval(argv: list[str]) -> float:
    for arg in argv:
        if arg.startswith("--floor-bound="):
            return float(arg[len("--floor-bound="):])
    return 0.0


def _test_floor(series: dict, interval: float) -> float:
    """The fewest openings per second that open every valve at least once per ``interval``
    (s), given the run's own openings (a run without health checks): each stretch ``g`` a
    valve stays closed needs ``ceil(g / interval) - 1`` test openings at the least, placed
    with hindsight, and a test opening checks one valve (a pair test: two openings, two
    valves). A floor for health checks that do not change the tracking's own pulses."""
    valves = np.asarray(series["valves"]).astype(bool)
    t = np.asarray(series["t"], dtype=float)
    starts = np.diff(np.vstack([np.zeros((1, valves.shape[1]), dtype=bool), valves]).astype(int), axis=0) == 1
    tests = 0
    for i in range(valves.shape[1]):
        gaps = np.diff(np.concatenate([[t[0]], t[starts[:, i]], [t[-1]]]))
        tests += int(sum(max(0, math.ceil(g / interval - 1e-9) - 1) for g in gaps))
    return float((starts.sum() + tests) / (t[-1] - t[0]))
