"""The closed loop: component registry and the multi-rate loop."""

from .loop import LoopResult, run_closed_loop
from .registry import build_component, resolve_component

__all__ = ["LoopResult", "run_closed_loop", "build_component", "resolve_component"]
