"""Statistics of a campaign per group, and the criteria's verdicts.

A group is every run that shares scenario, preset, floor, grid values and reality (its
runs differ only by seed). Its statistics are over the runs that produced metrics
(``ok`` and ``diverged``); runs that raised are counted as ``errors``. A run is a
*failure* when it diverged, raised, or broke a metric criterion with its own value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from flatfloor.experiments.campaign_criteria import Criterion, statistic

__all__ = ["STATISTICS", "SUMMARY_METRICS", "summarize_groups", "verdict"]

SUMMARY_METRICS = ("e_xy", "e_xy_max", "e_theta_deg", "firings_per_s", "impulse_Ns", "wheel_saturated_s")
"""Metrics summarised for every group (plus any a criterion names)."""
STATISTICS = ("mean", "median", "p95", "max", "min")


def summarize_groups(rows: Sequence[Mapping[str, Any]], criteria: Sequence[Criterion],
                     param_keys: Sequence[str]) -> list[dict]:
    """One entry per group, in order of first appearance.

    Returns
    -------
    list of dict
        ``{group, <param>: value, n, ok, diverged, errors, failures, seeds,
        metrics: {name: {mean, median, p95, max, min}}, criteria: [{text, value, passed}],
        passed}``.
    """
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(row["group"], []).append(row)
    names = list(SUMMARY_METRICS) + [c.metric for c in criteria if c.stat and c.metric not in SUMMARY_METRICS]
    out = []
    for group, members in groups.items():
        measured = [m for m in members if m["status"] != "error"]
        counts = {
            "n": len(members),
            "ok": sum(m["status"] == "ok" for m in members),
            "diverged": sum(m["status"] == "diverged" for m in members),
            "errors": sum(m["status"] == "error" for m in members),
            "failures": sum(m["status"] != "ok" or bool(m.get("broken")) for m in members),
        }
        entry: dict[str, Any] = {"group": group, **{k: members[0].get(k) for k in param_keys}, **counts,
                                 "seeds": [m.get("seed") for m in members]}
        entry["metrics"] = {
            name: {stat: statistic([_number(m.get(name)) for m in measured], stat) for stat in STATISTICS}
            for name in names
        }
        verdicts = []
        for crit in criteria:
            if crit.stat is None:
                value = float(counts[crit.metric])
            else:
                value = statistic([_number(m.get(crit.metric)) for m in measured], crit.stat)
            verdicts.append({"text": crit.text, "value": value, "passed": crit.holds(value)})
        entry["criteria"] = verdicts
        entry["passed"] = all(v["passed"] for v in verdicts) and counts["errors"] == 0
        out.append(entry)
    return out


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def verdict(summary: Sequence[Mapping[str, Any]]) -> bool:
    """Whether every group met every criterion and no run raised."""
    return all(g["passed"] for g in summary)
