"""``flatfloor identify``: write an excitation scenario, or identify a platform from logs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="identify the platform (mass, inertia, CoM, thrusters, valve delays, wheel) from logs",
        description="With --excite: write an excitation scenario for 'flatfloor run' (or a lab's platform) that "
        "makes every parameter observable. Otherwise: estimate the platform from run folders or ROS 2 bags (pose, "
        "wheel speed, valve and wheel commands), print each estimate with its 1-sigma uncertainty and write a "
        "platform file. Nothing is written unless the estimate is complete. See docs/identification.md.",
    )
    p.add_argument("logs", nargs="*", metavar="RUN_DIR|BAG", help="run folders or rosbag2 folders of the excitation")
    p.add_argument("-o", "--out", required=True, help="file to write: the scenario (--excite) or the platform YAML")
    p.add_argument("--excite", action="store_true", help="write the excitation scenario instead of identifying")
    p.add_argument("--platform", metavar="FILE",
                   help="the nominal platform file (default: the run's, else the ESA platform); its rotor inertia "
                   "and thruster mount points set the scales")
    p.add_argument("--floor", help="the floor map the platform ran on (default: the run's; flat for a bag)")
    p.add_argument("--duration", type=float, default=600.0, help="--excite: seconds of excitation (default 600)")
    p.add_argument("--station", default="0,0", metavar="X,Y", help="--excite: where to keep station, m (default 0,0)")
    p.add_argument("--window", type=float, help="seconds over which the unmodelled floor push is constant (default 10)")
    p.add_argument("--bootstrap", type=int, help="random draws propagating the uncertainties (default 200)")
    p.add_argument("--report", metavar="JSON", help="also write the estimates and uncertainties as JSON")
    p.set_defaults(func=_run)


def _write_atomic(path: Path, text: str) -> None:
    from flatfloor.io.atomic import atomic_write

    atomic_write(path, text)


def _excite(args: argparse.Namespace) -> int:
    import yaml

    from flatfloor.core.errors import ConfigError
    from flatfloor.identification.excite import excitation_scenario

    if args.logs:
        raise ConfigError("--excite writes a scenario and takes no logs; drop the RUN_DIR/BAG arguments")
    try:
        station = tuple(float(v) for v in args.station.split(","))
    except ValueError:
        station = ()
    if len(station) != 2:
        raise ConfigError(f"--station {args.station!r}: expected X,Y in m, e.g. 0,0")
    scenario = excitation_scenario(args.platform or "default", args.duration, (station[0], station[1]),
                                   args.floor or "default")
    out = Path(args.out)
    if not out.absolute().parent.is_dir():
        raise ConfigError(f"-o {out}: the folder {out.absolute().parent} does not exist; create it first")
    _write_atomic(out, "# flatfloor identify --excite: run it with 'flatfloor run THIS_FILE --out RUN_DIR'\n"
                  + yaml.safe_dump(scenario, sort_keys=False, default_flow_style=None))
    prog = scenario["modulator"]["program"]
    pulses = sum(1 for e in prog if e.get("thrusters"))
    print(f"excitation: {args.duration:g} s at ({station[0]:g}, {station[1]:g}), four headings, {pulses} scripted "
          f"pulses, {sum(1 for e in prog if 'tau' in e)} wheel steps")
    print(f"scenario: {out} (run it: flatfloor run {out} --out RUN_DIR)")
    return 0


def _identify(args: argparse.Namespace) -> int:
    import json
    import time

    from flatfloor.core.errors import ConfigError
    from flatfloor.identification.data import concat_logs
    from flatfloor.identification.estimator import IdentifyConfig, identify
    from flatfloor.identification.output import report_dict, report_rows, write_platform
    from flatfloor.identification.sources import load_log, run_nominal
    from flatfloor.model.floor import Floor
    from flatfloor.model.platform import Platform

    if not args.logs:
        raise ConfigError("give the run folders or bags to identify from (or --excite to write the excitation)")
    logs, configs = [], []
    for spec in args.logs:
        log, cfg = load_log(spec)
        logs.append(log)
        configs.append(cfg)
    run_platform, run_floor = run_nominal(next((c for c in configs if c is not None), None))
    nominal = Platform.load(args.platform) if args.platform else (run_platform or Platform.default())
    floor = Floor.load(args.floor) if args.floor else run_floor
    options = {k: v for k, v in (("window", args.window), ("bootstrap", args.bootstrap)) if v is not None}
    config = IdentifyConfig(**options)
    t0 = time.perf_counter()
    result = identify(concat_logs(logs), nominal, floor, config)
    took = time.perf_counter() - t0
    out = write_platform(result, nominal, args.out)
    if args.report:
        _write_atomic(Path(args.report), json.dumps(report_dict(result, nominal), indent=2) + "\n")
    print(f"identified from {len(logs)} log(s), {result.info['duration_s']:.0f} s, in {took:.2f} s "
          f"(residual rms: position {result.residual_rms['position_m'] * 1e3:.2f} mm, heading "
          f"{result.residual_rms['heading_rad'] * 57.2958:.3f} deg)")
    print(f"{'estimate':<26} {'value':>12} {'1-sigma':>10} {'nominal':>10}  unit")
    for name, value, sigma, nom, unit in report_rows(result, nominal):
        nom_s = "-" if nom is None else f"{nom:.5g}"
        print(f"{name:<26} {value:>12.5g} {sigma:>10.2g} {nom_s:>10}  {unit}")
    print(f"platform file: {out}")
    return 0


def _run(args: argparse.Namespace) -> int:
    if args.excite:
        return _excite(args)
    rc = _identify(args)
    sys.stdout.flush()
    return rc
