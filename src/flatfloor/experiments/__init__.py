"""The paper's experiments: resolve a run config, plan, track, write the run folder.

The names below are imported on first use, so that a submodule (e.g.
:mod:`flatfloor.experiments.outputs`, which ``flatfloor run`` forks its output worker
from before anything heavy is loaded) can be imported without the whole tracker.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from flatfloor.experiments.run import RunResult, run_experiment
    from flatfloor.experiments.sweep import summarize, sweep
    from flatfloor.system.config import PRESETS, resolve_config

_LAZY = {
    "PRESETS": "flatfloor.system.config",
    "resolve_config": "flatfloor.system.config",
    "RunResult": "flatfloor.experiments.run",
    "run_experiment": "flatfloor.experiments.run",
    "summarize": "flatfloor.experiments.sweep",
    "sweep": "flatfloor.experiments.sweep",
}

__all__ = ["PRESETS", "resolve_config", "RunResult", "run_experiment", "summarize", "sweep"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'flatfloor.experiments' has no attribute {name!r}")
