"""State estimators behind :class:`flatfloor.core.interfaces.Observer`: the Kalman filter and the raw pass-through."""

from flatfloor.estimation.kalman import KalmanObserver
from flatfloor.estimation.raw import MeasurementObserver

__all__ = ["KalmanObserver", "MeasurementObserver"]
