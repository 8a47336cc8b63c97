"""The paper's experiments: resolve a run config, plan, track, write the run folder."""

from .config import PRESETS, resolve_config
from .run import RunResult, run_experiment
from .sweep import summarize, sweep

__all__ = ["PRESETS", "resolve_config", "RunResult", "run_experiment", "summarize", "sweep"]
