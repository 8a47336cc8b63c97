"""The tracker's control components (paper section 4): the TVLQR controller, the
allocators and the Sigma-Delta modulators, behind the interfaces of
:mod:`flatfloor.core.interfaces`. Estimators are in :mod:`flatfloor.estimation`."""

from flatfloor.control.allocation import BoundedAllocator, ClipAllocator, NNLSAllocator, PairAllocator, auto_allocator
from flatfloor.control.sigma_delta import SigmaDeltaModulator
from flatfloor.control.tvlqr import TVLQRController
from flatfloor.control.wrench_sigma_delta import WrenchSigmaDeltaModulator

__all__ = [
    "BoundedAllocator",
    "ClipAllocator",
    "NNLSAllocator",
    "PairAllocator",
    "SigmaDeltaModulator",
    "TVLQRController",
    "WrenchSigmaDeltaModulator",
    "auto_allocator",
]
