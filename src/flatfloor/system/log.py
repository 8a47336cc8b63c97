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
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from flatfloor.core.messages import Y_CHANNELS, Estimate, Measurement, ValveCommand
from flatfloor.core.signals import NX
from flatfloor.system.schedule import Schedule

__all__ = ["SeriesLog", "channel_series"]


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
        self.t = np.empty(n)
        self.x_true = np.empty((n, NX))
        self.y_meas = np.empty((n, NX))
        self.valves = np.empty((n, n_thrusters), dtype=bool)
        self.tau = np.empty(n)
        self.floor_wrench = np.empty((n, 3))
        self.x_est = np.full((n, NX), np.nan)
        self.disturbance_est = np.full((n, 3), np.nan)
        self.u_cmd = np.full((n, nu), np.nan)
        self._controls: set[int] = set()
        self.channels: dict[str, tuple[str, np.ndarray]] = {
            key: (name, np.full(n if size == 1 else (n, size), np.nan))
            for key, (name, size) in channel_series(channels or {}).items()}

    def record(self, tick: int, t: float, x_true: np.ndarray, meas: Measurement, command: ValveCommand,
               floor_wrench: np.ndarray, estimate: Estimate | None = None, u: np.ndarray | None = None) -> int:
        """Log measurement tick ``tick`` (at time ``t``, s); returns its row.
        ``estimate`` and ``u`` may come later (:meth:`put_estimate`, :meth:`put_control`)."""
        i = self.n
        self.tick[i] = tick
        self.t[i] = t
        self.x_true[i] = x_true
        self.y_meas[i] = meas.y
        self.valves[i] = command.valves
        self.tau[i] = command.tau
        self.floor_wrench[i] = floor_wrench
        if estimate is not None:
            self.x_est[i] = estimate.x
            self.disturbance_est[i] = estimate.disturbance
        if u is not None:
            self.u_cmd[i] = u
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

    def series(self, trajectory=None) -> dict[str, np.ndarray]:
        """The logged rows by run-folder key (copies). A closed-loop log needs the
        ``trajectory`` tracked, for ``x_ref``."""
        n = self.n
        out = {"t": self.t[:n].copy(), "x_true": self.x_true[:n].copy(), "y_meas": self.y_meas[:n].copy()}
        if self.closed_loop:
            t = out["t"]
            out["x_est"] = self.x_est[:n].copy()
            out["disturbance_est"] = self.disturbance_est[:n].copy()
            out["x_ref"] = trajectory.state_at(np.clip(t, trajectory.t0, trajectory.tf))
            out["u_cmd"] = self.u_cmd[:n].copy()
        out.update(valves=self.valves[:n].copy(), tau=self.tau[:n].copy(), floor_wrench=self.floor_wrench[:n].copy())
        for key, (_, column) in self.channels.items():
            out[key] = column[:n].copy()
        return out
