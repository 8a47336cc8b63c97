"""Pass/fail criteria of a campaign, parsed without ``eval``.

A criterion is ``"<metric>_<statistic> <op> <number>"`` over a group's runs, e.g.
``"e_xy_p95 <= 0.02"`` (95th percentile of ``e_xy`` at most 2 cm) or
``"firings_per_s_max <= 3"``; or a count, ``"failures == 0"`` / ``"diverged <= 1"``.
Statistics: ``mean``, ``median``, ``p<N>`` (percentile N, 0..100), ``max``, ``min``.
A run *fails* a metric criterion when its own value breaks the bound (for the groups'
failure counts, and to decide which runs keep a full run folder).
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError

__all__ = ["COUNTS", "METRICS", "Criterion", "parse_criteria", "parse_criterion", "statistic"]

_OPS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt, "==": operator.eq,
}
METRICS = ("e_x", "e_y", "e_xy", "e_theta_deg", "e_xy_max", "e_theta_max_deg", "e_xy_final", "firings_per_s",
           "openings", "impulse_Ns", "wheel_saturated_s", "wheel_torque_clipped_s", "valve_violations",
           "duration_s", "plan_cost")
"""The numeric run metrics a criterion may name (a test checks a run reports them all)."""
COUNTS = ("failures", "diverged", "errors")
"""Group counts a criterion may bound instead of a metric statistic."""
_FORM = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|==|<|>)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$")
_STAT = re.compile(r"^(.+)_(mean|median|max|min|p(\d{1,2}(?:\.\d+)?|100))$")
_EXAMPLE = "e.g. 'e_xy_p95 <= 0.02', 'firings_per_s_max <= 3' or 'failures == 0'"


@dataclass(frozen=True)
class Criterion:
    """``metric``'s ``stat`` over a group compared by ``op`` with ``bound``; ``stat``
    is None for a count (``metric`` one of :data:`COUNTS`)."""

    text: str
    metric: str
    stat: str | None
    op: str
    bound: float

    def holds(self, value: float) -> bool:
        """Whether ``value`` (the group statistic, or one run's metric) meets the bound;
        NaN never does."""
        return not math.isnan(value) and _OPS[self.op](value, self.bound)


def parse_criterion(text: str) -> Criterion:
    """One criterion from its text (see the module docstring)."""
    if not isinstance(text, str):
        raise ConfigError(f"criterion {text!r}: expected a string such as {_EXAMPLE}")
    match = _FORM.match(text)
    if match is None:
        raise ConfigError(f"criterion {text!r}: expected '<metric>_<statistic> <op> <number>' with op one of "
                          f"{list(_OPS)}; {_EXAMPLE}")
    name, op, bound = match.group(1), match.group(2), float(match.group(3))
    if name in COUNTS:
        return Criterion(text.strip(), name, None, op, bound)
    stat = _STAT.match(name)
    if stat is None:
        raise ConfigError(f"criterion {text!r}: {name!r} names no statistic; end it with _mean, _median, _p95 "
                          f"(any percentile _p0.._p100), _max or _min, or bound a count {list(COUNTS)}; {_EXAMPLE}")
    return Criterion(text.strip(), stat.group(1), stat.group(2), op, bound)


def parse_criteria(items: object, metrics: Sequence[str] = METRICS) -> list[Criterion]:
    """The campaign's ``criteria`` list; ``metrics`` are the names a criterion may refer to."""
    if not isinstance(items, list):
        raise ConfigError(f"field 'criteria': expected a list of strings, got {items!r}; {_EXAMPLE}")
    out = []
    for i, item in enumerate(items):
        try:
            crit = parse_criterion(item)
        except ConfigError as exc:
            raise ConfigError(f"field 'criteria[{i}]': {exc}") from exc
        if crit.stat is not None and crit.metric not in metrics:
            raise ConfigError(f"field 'criteria[{i}]': {item!r}: unknown metric {crit.metric!r}; "
                              f"one of {sorted(metrics)}")
        out.append(crit)
    return out


def statistic(values: Sequence[float], stat: str) -> float:
    """``stat`` (mean, median, pN, max, min) of ``values``; NaN if any value is NaN
    or there are none."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 0 or np.isnan(arr).any():
        return math.nan
    if stat == "mean":
        return float(arr.mean())
    if stat == "median":
        return float(np.median(arr))
    if stat == "max":
        return float(arr.max())
    if stat == "min":
        return float(arr.min())
    return float(np.percentile(arr, float(stat[1:])))


def run_failures(criteria: Sequence[Criterion], metrics: Mapping[str, object]) -> list[str]:
    """The metric criteria one run's own values break (texts)."""
    broken = []
    for crit in criteria:
        if crit.stat is None:
            continue
        value = metrics.get(crit.metric)
        if not isinstance(value, (int, float)) or not crit.holds(float(value)):
            broken.append(crit.text)
    return broken
