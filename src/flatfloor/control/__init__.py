"""The tracker's components (paper section 4): TVLQR controller, allocators,
Sigma-Delta modulator and Kalman filter, behind the interfaces of
:mod:`flatfloor.control.protocols`."""

from .allocation import ClipAllocator, NNLSAllocator, PairAllocator
from .kalman import KalmanObserver
from .observers import MeasurementObserver
from .protocols import Allocator, BuildContext, Controller, Estimate, Modulator, Observer, ValveCommand
from .sigma_delta import SigmaDeltaModulator
from .tvlqr import TVLQRController

__all__ = [
    "Allocator",
    "BuildContext",
    "ClipAllocator",
    "Controller",
    "Estimate",
    "KalmanObserver",
    "MeasurementObserver",
    "Modulator",
    "NNLSAllocator",
    "Observer",
    "PairAllocator",
    "SigmaDeltaModulator",
    "TVLQRController",
    "ValveCommand",
]
