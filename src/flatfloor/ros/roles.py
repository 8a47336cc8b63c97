"""The node roles: the one list of the processes a ROS 2 run is made of.

Light on purpose (no DDS import), so the CLI can offer the roles without the
``ros`` extra installed.
"""

from __future__ import annotations

__all__ = ["ROLES", "STOP_ORDER"]

ROLES = ("planner", "recorder", "observer", "controller", "modulator", "sim")
"""Every node role, in start order: the planner and the recorder first (they serve
and record), the tracker's blocks, then the simulator that starts the clock."""

STOP_ORDER = ("sim", "controller", "modulator", "observer", "planner", "recorder")
"""The order a launch stops them: the clock first, the recorder last."""
