"""Timing of the floor's wrench on the default map (median of repeats, after warm-up).

- one :func:`floor_wrench_at` call from Python (call overhead dominated),
- :meth:`Floor.wrench` on a batch of states (compiled loop),
- :func:`floor_wrench_at` inside an njit loop, as the plant's RK4 calls it.
"""

from __future__ import annotations

import numba
import numpy as np

from benchmarks._timing import median_time
from flatfloor import Platform
from flatfloor.model.floor import Floor, floor_wrench_at


@numba.njit(cache=True)
def _loop(flat, heights, x0, y0, cell, bearings, mass, poses):
    acc = 0.0
    for k in range(poses.shape[0]):
        fx, fy, mz = floor_wrench_at(flat, heights, x0, y0, cell, bearings, mass, poses[k, 0], poses[k, 1], poses[k, 2])
        acc += fx + fy + mz
    return acc



def main(argv: list[str]) -> int:
    repeats = 3 if "--quick" in argv else 7
    floor, platform = Floor.default(), Platform.default()
    data = floor.kernel_data()
    bearings, mass = platform.bearing_positions, platform.mass
    rng = np.random.default_rng(0)
    k = 100_000
    states = np.zeros((k, 7))
    states[:, :3] = rng.uniform([-2.0, -4.0, -np.pi], [2.0, 4.0, np.pi], size=(k, 3))
    poses = np.ascontiguousarray(states[:, :3])

    floor_wrench_at(*data, bearings, mass, 0.1, 0.2, 0.3)
    floor.wrench(states[:10], platform)
    _loop(*data, bearings, mass, poses[:10])

    n_single = 10_000
    single = median_time(lambda: [floor_wrench_at(*data, bearings, mass, 0.1, 0.2, 0.3) for _ in range(n_single)], repeats)
    batch = median_time(lambda: floor.wrench(states, platform), repeats)
    compiled = median_time(lambda: _loop(*data, bearings, mass, poses), repeats)
    print(f"floor_wrench_at from Python: {single / n_single * 1e6:8.2f} us per call")
    print(f"Floor.wrench, batch of {k}: {batch / k * 1e9:8.1f} ns per state ({batch * 1e3:.1f} ms)")
    print(f"floor_wrench_at in an njit loop: {compiled / k * 1e9:8.1f} ns per call "
          f"({len(bearings)} bearings, bicubic); RK4 at 1 kHz needs 4 calls per ms")
    return 0
