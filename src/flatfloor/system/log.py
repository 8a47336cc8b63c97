"""The series of a run: one row per measurement tick, in the keys of
:mod:`flatfloor.io.runfolder`.

One log for every way of running the loop. The in-process loop records a whole row at
once; the simulator node records the plant's part (true state, measurement, command,
floor push) and fills the estimate and the controller's input in as their messages
arrive (:meth:`SeriesLog.put_estimate`, :meth:`SeriesLog.put_control`); what never
arrives stays NaN.

Sensor channels outside ``Measurement.y`` (the IMU's ``gyro`` and ``accel``, a plug-in
sensor's) are kept when the log is given the suite's channels: one series per channel,
``<sensor>_<channel>`` (``imu_gyro`` (N,), ``imu_accel`` (N, 2)), NaN in the rows where
the channel was not sampled (:meth:`SeriesLog.put_channels`). A suite of mocap and
encoder alone adds none, so such a run's series are what they always were.

The float series of a row live side by side in one table (``t``, ``x_true``,
``y_meas``, ``tau``, ``floor_wrench``, ``x_est``, ``disturbance_est``, ``u_cmd``: views
of its columns), so :meth:`SeriesLog.record` writes a row in one compiled call
(:func:`_record_row`) rather than ten numpy assignments (20001 rows in the 200 s
circle).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from flatfloor.core.jit import njit
from flatfloor.core.messages import Y_CHANNELS, Estimate, Measurement, ValveCommand
from flatfloor.core.signals import NX
from flatfloor.system.schedule import Schedule

__all__ = ["SeriesLog", "channel_series"]

# Columns of the float table: t, x_true, y_meas, tau, floor_wrench, x_est, disturbance_est, u_cmd.
_T, _X_TRUE, _Y_MEAS, _TAU, _FLOOR, _X_EST, _DIST, _U = 0, 1, 1 + NX, 1 + 2 * NX, 2 + 2 * NX, 5 + 2 * NX, 5 + 3 * NX, \
    8 + 3 * NX
_NX = NX  # a plain int: compiled in as a constant
_NONE = np.zeros(0)
"""An estimate or input not given (:func:`_record_row` leaves its columns as they are)."""


@njit
def _record_row(table, ticks, valve_rows, i, tick, t, x_true, y, valves, tau, floor_wrench, x_est, disturbance,
                u):  # pragma: no cover - compiled
    """Write row ``i``: the tick, the float columns (layout ``_T`` ... ``_U``) and the
    valve states; ``x_est``, ``disturbance`` and ``u`` only when not empty."""
    if (x_true.shape[0] != _NX or y.shape[0] != _NX or floor_wrench.shape[0] != 3
            or valves.shape[0] != valve_rows.shape[1] or x_est.shape[0] not in (0, _NX)
            or disturbance.shape[0] not in (0, 3) or u.shape[0] not in (0, table.shape[1] - _U)):
        raise ValueError("SeriesLog.record: x_true, y and x_est need 7 entries, the floor wrench and the "
                         "disturbance 3, the valves one per thruster and u the input's width")
    ticks[i] = tick
    row = table[i]
    row[_T] = t
    for j in range(_NX):
        row[_X_TRUE + j] = x_true[j]
        row[_Y_MEAS + j] = y[j]
    row[_TAU] = tau
    for j in range(3):
        row[_FLOOR + j] = floor_wrench[j]
    for j in range(x_est.shape[0]):
        row[_X_EST + j] = x_est[j]
    for j in range(disturbance.shape[0]):
        row[_DIST + j] = disturbance[j]
    for j in range(u.shape[0]):
        row[_U + j] = u[j]
    for j in range(valves.shape[0]):
        valve_rows[i, j] = valves[j]


def channel_series(channels: Mapping[str, tuple]) -> dict[str, tuple[str, int]]:
    """Series key -> (channel, size) of every channel outside ``Measurement.y`` among a
    suite's ``channels`` (:attr:`flatfloor.sim.sensors.Sensors.channels`: name ->
    (sensor, unit, size)); the key is ``<sensor>_<channel>``."""
    return {f"{sensor}_{name}": (name, int(size)) for name, (sensor, _unit, size) in channels.items()
            if name not in Y_CHANNELS}


class SeriesLog:
    """Preallocated series of a run on ``schedule`` (``schedule.n_samples`` rows).

    Parameters
    ----------
    schedule : Schedule
    n_thrusters, nu : int
        Valve count and width of the continuous input ``u``.
    closed_loop : bool
        Log the estimate and the controller's input (``x_est``, ``disturbance_est``,
        ``u_cmd``, and ``x_ref`` from the trajectory); an open-loop run has none.
    channels : mapping, optional
        The sensor suite's channels (:attr:`flatfloor.sim.sensors.Sensors.channels`):
        those outside ``y`` get a series each (:func:`channel_series`), filled by
        :meth:`put_channels`.
    """

    def __init__(self, schedule: Schedule, n_thrusters: int, nu: int, *, closed_loop: bool = True,
                 channels: Mapping[str, tuple] | None = None) -> None:
        n = schedule.n_samples
        self.schedule = schedule
        self.closed_loop = closed_loop
        self.n = 0
        self.tick = np.empty(n, dtype=np.int64)
        self.valves = np.empty((n, n_thrusters), dtype=bool)
        self._table = table = np.full((n, _U + nu), np.nan)  # the float series (module notes)
        self.t = table[:, _T]
        self.x_true = table[:, _X_TRUE:_X_TRUE + NX]
        self.y_meas = table[:, _Y_MEAS:_Y_MEAS + NX]
        self.tau = table[:, _TAU]
        self.floor_wrench = table[:, _FLOOR:_FLOOR + 3]
        self.x_est = table[:, _X_EST:_X_EST + NX]
        self.disturbance_est = table[:, _DIST:_DIST + 3]
        self.u_cmd = table[:, _U:_U + nu]
        self._controls: set[int] = set()
        self.channels: dict[str, tuple[str, np.ndarray]] = {
            key: (name, np.full(n if size == 1 else (n, size), np.nan))
            for key, (name, size) in channel_series(channels or {}).items()}

    def record(self, tick: int, t: float, x_true: np.ndarray, meas: Measurement, command: ValveCommand,
               floor_wrench: np.ndarray, estimate: Estimate | None = None, u: np.ndarray | None = None) -> int:
        """Log measurement tick ``tick`` (at time ``t``, s); returns its row.
        ``estimate`` and ``u`` may come later (:meth:`put_estimate`, :meth:`put_control`)."""
        i = self.n
        if i >= len(self.tick):
            raise IndexError(f"the series log is full: {len(self.tick)} rows (schedule.n_samples)")
        if estimate is None:
            x_est = disturbance = _NONE
        else:
            x_est, disturbance = estimate.x, estimate.disturbance
        _record_row(self._table, self.tick, self.valves, i, tick, t, x_true, meas.y, command.valves, command.tau,
                    floor_wrench, x_est, disturbance, _NONE if u is None else u)
        self.n = i + 1
        return i

    def put_channels(self, row: int, meas: Measurement) -> None:
        """Log the channels of ``meas`` that have a series (:attr:`channels`) and were
        sampled now into row ``row``; the others stay NaN there."""
        fresh = meas.channels
        if not fresh:
            return
        for name, column in self.channels.values():
            part = fresh.get(name)
            if part is not None:
                column[row] = part[0] if column.ndim == 1 else part

    def put_estimate(self, tick: int, x: np.ndarray, disturbance: np.ndarray) -> None:
        """The estimate of tick ``tick`` (kept for measurement ticks; the first wins)."""
        row = self.schedule.row(tick)
        if row is not None and 0 <= row < len(self.t) and np.isnan(self.x_est[row, 0]):
            self.x_est[row] = x
            self.disturbance_est[row] = disturbance

    def put_control(self, tick: int, u: np.ndarray) -> None:
        """The controller's input of controller tick ``tick``: the input of every row
        from ``tick`` to the next controller tick (the first message of a tick wins)."""
        if tick in self._controls or tick < 0 or tick % self.schedule.control:
            return
        self._controls.add(tick)
        m = self.schedule.measure
        first = -(-tick // m)
        last = min((tick + self.schedule.control - 1) // m, len(self.t) - 1)
        if first <= last:
            self.u_cmd[first:last + 1] = u

    def incomplete_rows(self, last: int = 5) -> int:
        """How many of the last ``last`` rows logged still lack their estimate or (closed
        loop) their controller input: those come later over ROS (:meth:`put_estimate`,
        :meth:`put_control`)."""
        rows = slice(max(0, self.n - last), self.n)
        missing = np.isnan(self.x_est[rows, 0])
        if self.closed_loop and self.u_cmd.shape[1] > 0:
            missing |= np.isnan(self.u_cmd[rows, 0])
        return int(np.sum(missing))

    def rows(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        """Rows ``lo`` to ``hi`` (exclusive) of every logged series by run-folder key,
        ``x_ref`` aside (copies): what a run's bag is made of, for a writer taking the
        rows as the loop goes (:meth:`series` is these for all rows, plus ``x_ref``)."""
        rows = slice(lo, hi)
        out = {"t": self.t[rows].copy(), "x_true": self.x_true[rows].copy(), "y_meas": self.y_meas[rows].copy()}
        if self.closed_loop:
            out["x_est"] = self.x_est[rows].copy()
            out["disturbance_est"] = self.disturbance_est[rows].copy()
            out["u_cmd"] = self.u_cmd[rows].copy()
        out.update(valves=self.valves[rows].copy(), tau=self.tau[rows].copy(),
                   floor_wrench=self.floor_wrench[rows].copy())
        for key, (_, column) in self.channels.items():
            out[key] = column[rows].copy()
        return out

    def series(self, trajectory=None) -> dict[str, np.ndarray]:
        """The logged rows by run-folder key (copies). A closed-loop log needs the
        ``trajectory`` tracked, for ``x_ref``."""
        out = self.rows(0, self.n)
        if not self.closed_loop:
            return out
        x_ref = trajectory.state_at(np.clip(out["t"], trajectory.t0, trajectory.tf))
        keys = list(out)  # x_ref after the estimate, where run folders have always had it
        at = keys.index("u_cmd")
        return {**{k: out[k] for k in keys[:at]}, "x_ref": x_ref, **{k: out[k] for k in keys[at:]}}
