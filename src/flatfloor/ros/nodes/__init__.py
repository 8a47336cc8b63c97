"""The nodes: one process per component, each built from the run config.

========== ============================== =====================================
role       runs                           publishes
========== ============================== =====================================
sim        plant + sensors (+ fail-safe)  /clock, pose, twist, joint_states,
                                          ground_truth/odom, wrench/floor
observer   the ``observer:`` component    estimate, odom
controller ``controller:`` + ``allocator:`` control
modulator  the ``modulator:`` component   thrusters_command, wrench/reaction_wheel
planner    the ``planner:`` component     planned_trajectory, planned_path;
                                          serves plan_trajectory
recorder   a ROS 2 bag of all topics      (writes RUN_DIR/bag)
========== ============================== =====================================
"""

from __future__ import annotations

from flatfloor.ros.nodes.base import NodeError, RosNode
from flatfloor.ros.nodes.controller import ControllerNode
from flatfloor.ros.nodes.modulator import ModulatorNode
from flatfloor.ros.nodes.observer import ObserverNode
from flatfloor.ros.nodes.planner import PlannerNode
from flatfloor.ros.nodes.recorder import RecorderNode
from flatfloor.ros.nodes.sim import SimNode
from flatfloor.ros.roles import ROLES

__all__ = ["ROLES", "NODE_CLASSES", "NodeError", "RosNode", "make_node"]

NODE_CLASSES: dict[str, type[RosNode]] = {
    "sim": SimNode,
    "observer": ObserverNode,
    "controller": ControllerNode,
    "modulator": ModulatorNode,
    "planner": PlannerNode,
    "recorder": RecorderNode,
}
"""Node role (one of :data:`flatfloor.ros.roles.ROLES`) -> class."""


def make_node(role: str, config: dict, settings, **kwargs) -> RosNode:
    """Build the node of ``role`` (one of :data:`ROLES`)."""
    from flatfloor.core.errors import ConfigError

    try:
        cls = NODE_CLASSES[role]
    except KeyError:
        raise ConfigError(f"unknown node role {role!r}; roles: {list(ROLES)}") from None
    return cls(config, settings, **kwargs)
