"""The planner node: plans the run's waypoints, publishes the plan, answers requests.

At start it plans the config's waypoints with the configured planner (as
:func:`flatfloor.experiments.run.plan_waypoints` does in-process) and publishes the
result on ``planned_trajectory`` (``flatfloor_msgs/Trajectory``) and, for viewers,
``planned_path`` (``nav_msgs/Path``), both latched: a node that starts later still
gets them. With a run folder it also writes ``plan.json``.

It then serves ROS 2 service ``plan_trajectory`` (``flatfloor_msgs/srv/PlanTrajectory``;
DDS topics ``rq/plan_trajectoryRequest`` and ``rr/plan_trajectoryReply``, the
request/reply layout of ``rmw_cyclonedds_cpp``): a request carries waypoint times and
states, the reply the trajectory or the planner's error. Replies do not change the
plan the running nodes track.
"""

from __future__ import annotations

import secrets
import struct
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from flatfloor.core.errors import FlatfloorError
from flatfloor.core.signals import NX
from flatfloor.core.trajectory import Trajectory
from flatfloor.planning.waypoints import Waypoints
from flatfloor.ros import codec
from flatfloor.ros.dds import Publisher, Subscription
from flatfloor.ros.interfaces import SERVICES, dds_topic_name, topic
from flatfloor.ros.nodes.base import NodeError, RosNode
from flatfloor.ros.typestore import store_name, typestore
from flatfloor.system.registry import build_component

__all__ = ["PlannerNode", "PlanClient", "PlanReply", "service_topics", "encode_request", "decode_reply"]

_HEADER = struct.Struct("<Qq")


def service_topics(namespace: str = "") -> tuple[str, str]:
    """DDS request and reply topics of the planning service."""
    name = SERVICES[0].name
    return dds_topic_name(name, namespace, "rq") + "Request", dds_topic_name(name, namespace, "rr") + "Reply"


def _with_header(payload: bytes, client: int, sequence: int) -> bytes:
    """rmw_cyclonedds's sample: encapsulation, (client id, sequence), message body."""
    return bytes(payload[:4]) + _HEADER.pack(client, sequence) + bytes(payload[4:])


def _split_header(data: bytes) -> tuple[int, int, bytes]:
    client, sequence = _HEADER.unpack_from(data, 4)
    return client, sequence, data[:4] + data[4 + _HEADER.size:]


def encode_request(waypoints: Waypoints, client: int, sequence: int) -> bytes:
    """A ``plan_trajectory`` request sample for ``waypoints``."""
    spec = SERVICES[0]
    name = store_name(spec.request_type)
    msg = typestore().types[name](
        waypoints.name, np.array(waypoints.times, dtype=float), np.array(waypoints.states, dtype=float).reshape(-1)
    )
    return _with_header(bytes(typestore().serialize_cdr(msg, name)), client, sequence)


def decode_reply(data: bytes):
    """``(client, sequence, response)`` of a ``plan_trajectory`` reply sample."""
    client, sequence, body = _split_header(data)
    return client, sequence, typestore().deserialize_cdr(body, store_name(SERVICES[0].response_type))


class PlannerNode(RosNode):
    """Runs the configured planner (``planner:`` section) as a node."""

    role = "planner"

    def __init__(self, config, settings, **kwargs) -> None:
        super().__init__(config, settings, **kwargs)
        self.planner = build_component("planner", config.get("planner"), self.setup.context)
        p = self.participant
        self._trajectory_pub = p.publisher(topic("planned_trajectory"))
        self._path_pub = p.publisher(topic("planned_path"))
        spec = SERVICES[0]
        request_topic, reply_topic = service_topics(settings.namespace)
        self._requests = Subscription(p, request_topic, spec.request_type, "default")
        p.attach(self._requests)
        self._replies = Publisher(p, reply_topic, spec.response_type, "default")

    def run(self) -> int:
        start = time.perf_counter()
        plan = self.planner.plan(self.setup.waypoints)
        plan_s = time.perf_counter() - start
        trajectory = plan.trajectory
        ns = codec.SimClock(trajectory.t0, self.setup.context.plant_dt).t0_ns
        self.sim_ns = ns
        self._trajectory_pub.publish(codec.trajectory_message(trajectory, ns, self.setup.waypoints.name))
        self._path_pub.publish(codec.path_message(trajectory, ns))
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            plan.save(self.out / "plan.json")
        self.write_sidecar({"plan_s": plan_s, "plan_cost": plan.total_cost, "n_segments": plan.n_segments})
        self.log("info", f"planned {plan.n_segments} segments in {plan_s:.2f} s (cost {plan.total_cost:.4g})")
        self.ready()
        while not self.stopping:
            for data in self._requests.take_raw():
                self._answer(data)
            self.spin(0.1)
        return 0

    def _answer(self, data: bytes) -> None:
        spec = SERVICES[0]
        store = typestore()
        client, sequence, body = _split_header(data)
        request_name, response_name = store_name(spec.request_type), store_name(spec.response_type)
        response = store.types[response_name]
        empty = store.types["flatfloor_msgs/msg/Trajectory"](codec.header(0), "", 0, np.zeros(0), np.zeros(0),
                                                                np.zeros(0), np.zeros(0))
        try:
            # rosbags builds the message classes at run time: its typing says only object.
            request: Any = store.deserialize_cdr(body, request_name)
            times = np.asarray(request.times, dtype=float)
            states = np.asarray(request.states, dtype=float)
            if states.size != times.size * NX:
                raise ValueError(f"states has {states.size} values, expected {times.size} x {NX}")
            waypoints = Waypoints(times, states.reshape(times.size, NX), name=request.name or "request")
            plan = self.planner.plan(waypoints)
            ns = codec.SimClock(plan.trajectory.t0, self.setup.context.plant_dt).t0_ns
            reply = response(True, "", codec.trajectory_message(plan.trajectory, ns, waypoints.name),
                             plan.total_cost, plan.solve_time)
            self.log("info", f"planned request {sequence}: {plan.n_segments} segments")
        except (FlatfloorError, ValueError) as exc:
            reply = response(False, str(exc), empty, float("nan"), 0.0)
            self.log("warn", f"request {sequence} refused: {exc}")
        payload = bytes(store.serialize_cdr(reply, response_name))
        self._replies.publish_raw(_with_header(payload, client, sequence))


@dataclass
class PlanReply:
    """A ``plan_trajectory`` reply: the trajectory (None if planning failed), the
    planner's message, the plan's cost and solver time (s)."""

    success: bool
    message: str
    trajectory: Trajectory | None
    cost: float
    solve_time: float


class PlanClient:
    """Calls the planner node's ``plan_trajectory`` service from a participant.

    Parameters
    ----------
    participant : flatfloor.ros.dds.Participant
    """

    def __init__(self, participant) -> None:
        spec = SERVICES[0]
        request_topic, reply_topic = service_topics(participant.settings.namespace)
        self.participant = participant
        self._requests = Publisher(participant, request_topic, spec.request_type, "default")
        self._replies = Subscription(participant, reply_topic, spec.response_type, "default")
        participant.attach(self._replies)
        self.client_id = secrets.randbits(64)
        self._sequence = 0

    def call(self, waypoints: Waypoints, timeout_s: float = 60.0) -> PlanReply:
        """Plan ``waypoints``; :class:`NodeError` if no planner answers within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self._requests.matched == 0 or self._replies.matched == 0:
            if time.monotonic() > deadline:
                raise NodeError(f"no planner serves {SERVICES[0].name} on domain "
                                f"{self.participant.settings.domain_id} (flatfloor node planner)")
            time.sleep(0.02)
        self._sequence += 1
        self._requests.publish_raw(encode_request(waypoints, self.client_id, self._sequence))
        while time.monotonic() < deadline:
            for data in self._replies.take_raw():
                client, sequence, reply = decode_reply(data)
                if client == self.client_id and sequence == self._sequence:
                    trajectory = codec.trajectory_from(reply.trajectory) if reply.success else None
                    return PlanReply(bool(reply.success), str(reply.message), trajectory, float(reply.cost),
                                     float(reply.solve_time))
            self.participant.wait(min(0.1, max(0.0, deadline - time.monotonic())))
        raise NodeError(f"the planner did not answer request {self._sequence} within {timeout_s:g} s")
