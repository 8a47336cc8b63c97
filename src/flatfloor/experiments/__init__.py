"""The paper's experiments: resolve a run config, plan, track, write the run folder."""

from flatfloor.experiments.run import RunResult, run_experiment
from flatfloor.experiments.sweep import summarize, sweep
from flatfloor.system.config import PRESETS, resolve_config

__all__ = ["PRESETS", "resolve_config", "RunResult", "run_experiment", "summarize", "sweep"]
