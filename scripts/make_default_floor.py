"""Make the shipped floor maps, ``src/flatfloor/data/floors/{default,paperlike}_floor.{png,yaml}``.

The measured DEM of the ESA ORGL flat floor that the paper used (section 3.2, Fig. 3)
is not public, so flatfloor ships a synthetic map with the same format and the
features the paper names. Run from the repository root::

    .venv/bin/python scripts/make_default_floor.py                       # the default map
    .venv/bin/python scripts/make_default_floor.py --variant paperlike   # the paper-like map
    .venv/bin/python scripts/make_default_floor.py -o DIR                # writes DIR/default_floor.*

What the map is
---------------
- 513 x 513 px, 16-bit grayscale PNG (Gazebo: square, side 2^N + 1), 2 cm per px, so
  the image spans 10.24 m x 10.24 m; the world origin is at the centre of the floor
  (``origin: [-5.12, -5.12]``).
- Usable floor 4.8 m x 9 m: ``floor_area: [-2.4, 2.4, -4.5, 4.5]`` (FACTS.md).
- Relief on the floor, lowest to highest point, scaled to exactly ``RELIEF`` = 0.8 mm
  (ESA: "smoothed to within 0.8 mm").
- The landmarks the paper names, in its world frame (Gaussian bumps and dips):
  a local maximum near (1.75, 1.5), a minimum near (0.5, 1.5), and a steep slope into
  a (narrower, deeper) minimum near (0, 2).
- A gentle large-scale undulation (a few random Fourier modes, wavelengths 3-9 m) and a
  fine roughness (white noise smoothed with a 0.12 m Gaussian), both drawn from
  ``numpy.random.default_rng(SEED)``.
- Outside the floor area the height blends (C1 smoothstep over ``BLEND`` = 0.1 m) to
  the medium height, the middle of the floor's range (as the paper's map does).

The constants below were tuned once so that the rms of the floor's push on the default
platform (221.67 kg, three bearings at 0.25 m) along the paper's test circle (radius
0.5 m, centre (0.5, 2.0), heading 0) is about 0.5 N: the paper's results fit roughly
0.2 N rms, and a prototype on a 0.46 mm-relief floor used 0.66 N rms (FACTS.md).
The ``paperlike`` variant is the same seeded map with its relief scaled to
``VARIANTS["paperlike"]`` = 0.29 mm, so that its push along the circle is 0.20 N rms,
the level at which the paper's two simulated results (3.3 cm flat, 7.6 cm on its map)
fit (FACTS.md). ESA's 0.8 mm is a bound ("within 0.8 mm"), so a measured floor with
less relief is as plausible; the shape, the landmarks and the seed are the default's,
so the two maps differ only in how hard they push (push is linear in relief).

The script prints the figures it measures on the written (quantised) map and stores
them in the YAML's ``generator`` block; ``tests/test_floor.py`` checks that the
shipped PNG is what this script makes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from flatfloor import Platform
from flatfloor.model.floor import Floor, local_maximum, local_minimum

SEED = 20240513
N_PX = 513                      # image side, px (2^9 + 1)
CELL = 0.02                     # m per px
FLOOR_AREA = (-2.4, 2.4, -4.5, 4.5)   # m, usable floor (4.8 m x 9 m)
RELIEF = 0.8e-3                 # m, peak-to-peak on the floor after scaling (default map)
VARIANTS = {"default": RELIEF, "paperlike": 0.29e-3}   # map name -> relief (m)
BLEND = 0.10                    # m, width of the blend to the medium height outside
# Landmarks (paper section 4.2): centre (m), signed amplitude (m, before scaling), sigma (m)
LANDMARKS = (
    ("local maximum", (1.75, 1.5), +0.30e-3, 0.30),
    ("minimum", (0.5, 1.5), -0.22e-3, 0.22),
    ("steep minimum", (0.0, 2.0), -0.28e-3, 0.15),
)
UNDULATION = 0.10e-3            # m, rms of the large-scale modes (before scaling)
N_MODES = 6
ROUGHNESS = 0.015e-3            # m, rms of the fine roughness (before scaling)
ROUGHNESS_SIGMA = 0.12          # m, correlation length of the roughness
CIRCLE = ((0.5, 2.0), 0.5)      # the paper's test circle: centre (m), radius (m)


def build_heights(seed: int = SEED, relief: float = RELIEF) -> np.ndarray:
    """Heights (m) at the grid nodes, shape (N_PX, N_PX), row 0 at the smallest y.

    The floor part is shifted so that its lowest point is 0 and scaled to ``relief``;
    outside the floor area the height blends to ``relief / 2``.
    """
    rng = np.random.default_rng(seed)
    half = (N_PX - 1) * CELL / 2.0
    axis = -half + CELL * np.arange(N_PX)
    xx, yy = np.meshgrid(axis, axis)

    h = np.zeros_like(xx)
    for _, (cx, cy), amp, sigma in LANDMARKS:
        h += amp * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2.0 * sigma**2))

    # large-scale undulation: random plane waves, wavelengths 3-9 m
    modes = np.zeros_like(xx)
    for _ in range(N_MODES):
        wavelength = rng.uniform(3.0, 9.0)
        direction = rng.uniform(0.0, 2.0 * np.pi)
        phase = rng.uniform(0.0, 2.0 * np.pi)
        k = 2.0 * np.pi / wavelength
        modes += np.cos(k * (np.cos(direction) * xx + np.sin(direction) * yy) + phase)
    h += UNDULATION * modes / np.sqrt(N_MODES / 2.0)

    # fine roughness: smoothed white noise, normalised to its rms
    noise = gaussian_filter(rng.standard_normal(xx.shape), ROUGHNESS_SIGMA / CELL, mode="wrap")
    h += ROUGHNESS * noise / noise.std()

    xa, xb, ya, yb = FLOOR_AREA
    on_floor = (xx >= xa - 1e-9) & (xx <= xb + 1e-9) & (yy >= ya - 1e-9) & (yy <= yb + 1e-9)
    lo, hi = h[on_floor].min(), h[on_floor].max()
    h = (h - lo) / (hi - lo) * relief

    # distance outside the floor area, and a C1 smoothstep to the medium height
    dx = np.maximum(np.maximum(xa - xx, xx - xb), 0.0)
    dy = np.maximum(np.maximum(ya - yy, yy - yb), 0.0)
    t = np.clip(np.hypot(dx, dy) / BLEND, 0.0, 1.0)
    s = t * t * (3.0 - 2.0 * t)
    return (1.0 - s) * h + s * (relief / 2.0)


def measure(floor: Floor, platform: Platform) -> dict:
    """Figures of merit of a map: relief, the floor's push along the test circle, and
    where the named landmarks are."""
    (cx, cy), radius = CIRCLE
    phi = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    states = np.zeros((phi.size, 7))
    states[:, 0] = cx + radius * np.cos(phi)
    states[:, 1] = cy + radius * np.sin(phi)
    w = floor.wrench(states, platform)
    push = np.hypot(w[:, 0], w[:, 1])
    found = {
        "local_maximum_near_1.75_1.5": local_maximum(floor, (1.75, 1.5), 0.4),
        "minimum_near_0.5_1.5": local_minimum(floor, (0.5, 1.5), 0.3),
        "minimum_near_0_2": local_minimum(floor, (0.0, 2.0), 0.3),
    }
    return {
        "relief_mm": round(floor.relief() * 1e3, 4),
        "circle": {"centre": list(CIRCLE[0]), "radius": CIRCLE[1], "heading": 0.0},
        "push_rms_N": round(float(np.sqrt(np.mean(push**2))), 4),
        "push_max_N": round(float(push.max()), 4),
        "torque_rms_Nm": round(float(np.sqrt(np.mean(w[:, 2] ** 2))), 4),
        "landmarks": {k: (None if v is None else [round(v[0], 3), round(v[1], 3)]) for k, v in found.items()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    repo = Path(__file__).resolve().parents[1]
    parser.add_argument("-o", "--out-dir", type=Path, default=repo / "src" / "flatfloor" / "data" / "floors",
                        help="folder to write VARIANT_floor.png and VARIANT_floor.yaml into")
    parser.add_argument("--seed", type=int, default=SEED, help=f"random seed (default {SEED})")
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="default",
                        help="which shipped map: default (0.8 mm relief) or paperlike (0.29 mm)")
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    png = args.out_dir / f"{args.variant}_floor.png"
    relief = VARIANTS[args.variant]

    floor = Floor.from_array(build_heights(args.seed, relief), CELL, floor_area=FLOOR_AREA, name=args.variant)
    height_range = (0.0, relief)
    comment = (
        "Synthetic DEM of the ESA ORGL flat floor (the measured map is not public).\n"
        "Made by scripts/make_default_floor.py; do not edit by hand, re-run the script.\n"
        "Grayscale 16-bit PNG, 513 x 513 px, 2 cm/px; image row 0 is the largest y."
    )
    description = ("Synthetic ORGL floor" + ("" if args.variant == "default" else
                   f" ({args.variant}: relief {relief * 1e3:.2f} mm, push about 0.2 N rms on the test circle)") +
                   ": paper landmarks (max near (1.75, 1.5), minimum near (0.5, 1.5), "
                   "steep minimum near (0, 2)), seeded undulation and roughness; medium height off the floor.")
    floor.save(png, bits=16, height_range=height_range, metadata={"description": description}, comment=comment)

    # measure on the map as written (quantised), then record the figures beside it
    written = Floor.from_file(png)
    figures = measure(written, Platform.default())
    generator = {"script": "scripts/make_default_floor.py", "seed": args.seed, "variant": args.variant, **figures}
    floor.save(png, bits=16, height_range=height_range,
               metadata={"description": description, "generator": generator}, comment=comment)

    print(f"wrote {png} and {png.with_suffix('.yaml')}")
    print(f"relief on the floor: {figures['relief_mm']:.3f} mm peak-to-peak")
    print(f"floor push along the circle r={CIRCLE[1]} m about {CIRCLE[0]}: rms {figures['push_rms_N']:.3f} N, "
          f"max {figures['push_max_N']:.3f} N; torque rms {figures['torque_rms_Nm']:.4f} N m")
    ok = True
    for name, pos in figures["landmarks"].items():
        ok &= pos is not None
        print(f"landmark {name}: {'found at ' + str(tuple(pos)) if pos else 'NOT FOUND'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
