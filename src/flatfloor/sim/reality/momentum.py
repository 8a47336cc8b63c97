"""Where a run's angular momentum came from: the external torque impulses on the true
platform, by cause (:func:`momentum_split`).

A wheel that holds the heading stores the platform's whole angular momentum about its
centre of mass, ``H = I thetadot + I_w omega_rw`` (``I`` the stack's inertia, the rotor
included; ``omega_rw`` relative to the body). ``H`` changes only by external torques, so
a wheel saturates when their impulse reaches ``I_w max_speed``; the wheel's bearing
friction is internal (it moves momentum between rotor and body, not in or out). The
causes, each about the true centre of mass ``c``:

- ``floor``: the floor's own torque (three pads on a curved floor; the push itself acts
  through the centre of mass, :func:`flatfloor.model.floor.floor_push_at`);
- ``thrusters as modelled``: the thrust the valves gave, as the model sees it (nominal
  force vectors and arms about the marker): the torque the controller meant;
- ``CoM lever on thrust``: ``-c x F`` of the true thrust: the thrusters fire through the
  marker, so holding the platform against the floor's push leaves this torque;
- ``thrust-vector errors``: the true force vectors' own error (magnitude and direction)
  on the true arms;
- ``valve timing``: each opening's impulse beyond its logged on-time, ``F (close_delay -
  open_delay + fall_time - rise_time)`` per opening, on the true arm (thrusters whose
  delays differ act like thrust errors);
- ``rest``: what the log cannot split (per-pulse thrust noise, tank blowdown, the
  command latency at the run's ends, the log's sampling).

Nothing that controls or estimates reads this: it is a diagnostic of a run against its
truth (``benchmarks/bench_reality.py --momentum``, ``docs/reality.md``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from flatfloor.model.platform import Platform

__all__ = ["momentum_split", "MOMENTUM_CAUSES"]

#: The causes of :func:`momentum_split`, in its order (the rest is what is left).
MOMENTUM_CAUSES = ("floor", "thrusters as modelled", "CoM lever on thrust", "thrust-vector errors", "valve timing")


def momentum_split(series: Mapping[str, np.ndarray], true: Platform, nominal: Platform) -> dict[str, float]:
    """The change of a run's angular momentum about the true centre of mass, split by cause.

    Parameters
    ----------
    series : mapping
        A run's logged series (``t``, ``x_true``, ``valves``, ``floor_wrench``; the run
        folder's keys), at a constant log period.
    true : Platform
        The drawn platform the plant flew (``Reality.platform``).
    nominal : Platform
        The model the controller was given (same thruster order).

    Returns
    -------
    dict
        ``dH`` (N m s, the change over the run), one impulse per cause of
        :data:`MOMENTUM_CAUSES` and ``rest`` (``dH`` less their sum), ``wheel_max`` and
        ``wheel_min`` (the wheel's momentum ``I_w omega_rw`` at its extremes, N m s),
        ``body_peak`` (the body's largest ``|I thetadot|``, N m s: the momentum a swinging
        heading exchanges with the wheel) and ``capacity`` (``I_w max_speed``, each way).
    """
    t = np.asarray(series["t"], float)
    x = np.asarray(series["x_true"], float)
    if t.shape[0] < 2 or x.shape != (t.shape[0], 7):
        raise ValueError(f"series: need t (n >= 2) and x_true (n, 7), got {t.shape} and {x.shape}")
    if true.n_thrusters != nominal.n_thrusters:
        raise ValueError(f"the true platform has {true.n_thrusters} thrusters, the model {nominal.n_thrusters}: "
                         "split a run against the model it was drawn around")
    dt = float(t[1] - t[0])
    valves = np.asarray(series["valves"], float)
    push = np.asarray(series["floor_wrench"], float)
    wheel = x[:, 6] * true.wheel.inertia
    total = true.inertia * x[:, 5] + wheel
    theta = x[:, 2]
    cx, cy = true.center_of_mass
    rcx = np.cos(theta) * cx - np.sin(theta) * cy
    rcy = np.sin(theta) * cx + np.cos(theta) * cy
    floor_own = push[:, 2] - (rcx * push[:, 1] - rcy * push[:, 0])  # logged about the marker
    force = np.array([th.force for th in true.thrusters])
    direction = np.array([th.direction for th in true.thrusters])
    arm = true.wrench_matrix[2, 1:]  # (p - c) x d
    commanded = valves @ (nominal.wrench_matrix[2, 1:] * np.array([th.force for th in nominal.thrusters]))
    actual = valves @ (arm * force)
    lever = valves @ (-(cx * direction[:, 1] - cy * direction[:, 0]) * force)
    openings = np.count_nonzero(np.diff(valves, axis=0, prepend=0.0) > 0.5, axis=0)
    extra = np.array([th.close_delay - th.open_delay + th.fall_time - th.rise_time for th in true.thrusters])
    parts = {
        "floor": float(floor_own.sum() * dt),
        "thrusters as modelled": float(commanded.sum() * dt),
        "CoM lever on thrust": float(lever.sum() * dt),
        "thrust-vector errors": float((actual - commanded - lever).sum() * dt),
        "valve timing": float(np.sum(openings * force * extra * arm)),
    }
    change = float(total[-1] - total[0])
    return {"dH": change, **parts, "rest": change - sum(parts.values()),
            "wheel_max": float(wheel.max()), "wheel_min": float(wheel.min()),
            "body_peak": float(np.abs(true.inertia * x[:, 5]).max()),
            "capacity": float(true.wheel.inertia * true.wheel.max_speed)}
