"""Simple observers: the raw measurement, as a baseline for filters."""

from __future__ import annotations

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Y_CHANNELS, Estimate, Measurement, ValveCommand
from flatfloor.core.signals import NX

__all__ = ["MeasurementObserver"]


class MeasurementObserver:
    """Pass the latest measurement through as the estimate (no filtering).

    Useful as the baseline a filter must beat, and for a controller test bench.
    """

    def __init__(self, context: BuildContext, **options) -> None:
        if options:
            raise ConfigError(f"observer 'raw' takes no options, got {sorted(options)}")
        self._cov = np.diag(context.sensors.sigmas**2)
        self._last = Estimate(0.0, np.zeros(NX), self._cov, np.zeros(3))

    def reset(self, measurement: Measurement) -> Estimate:
        return self.update(measurement)

    def predict(self, dt: float, command: ValveCommand) -> Estimate:
        return self._last

    def update(self, measurement: Measurement) -> Estimate:
        """The fresh channels of ``measurement``; a channel not sampled holds its last value."""
        y = measurement.y.copy()
        if measurement.channels is not None:
            for name, rows in Y_CHANNELS.items():
                if not measurement.fresh(name):
                    y[list(rows)] = self._last.x[list(rows)]
        self._last = Estimate(measurement.t, y, self._cov, np.zeros(3))
        return self._last
