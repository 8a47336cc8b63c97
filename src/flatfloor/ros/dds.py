"""DDS transport with ROS 2's conventions: settings, the Cyclone DDS config, QoS, and
thin publishers / subscriptions that move rosbags-serialised CDR.

Safe by default: unless :attr:`RosSettings.interface` names an interface, the
generated Cyclone DDS configuration (:func:`cyclonedds_xml`) uses the loopback
interface only, with multicast off and unicast discovery of peers on 127.0.0.1: no
packet leaves the machine. (Cyclone binds its receive sockets to all addresses; it
advertises and sends on loopback only.) The same XML, given to a ROS 2 process as
``CYCLONEDDS_URI``, lets it join the graph.

Samples are serialised by rosbags' type store and handed to Cyclone as bytes
(``cyclonedds._clayer.ddspy_write`` / ``ddspy_take``, the calls ``DataWriter.write``
and ``DataReader.take`` make after their own, slower, serialisation); the topic types
are the ``IdlStruct`` classes of :mod:`flatfloor.ros.msgs`, so discovery announces
ROS 2's type names.

Private by default: a launch without a domain id gets a free domain of its own
(:class:`DomainReservation`, a lock file per domain), so two runs on one machine never
meet. Every participant is on the ROS graph: USER_DATA ``enclave=/;`` and a
``ros_discovery_info`` sample naming its node and its readers and writers
(:mod:`flatfloor.ros.graph`), as ``rmw_cyclonedds_cpp`` does.
"""

from __future__ import annotations

import fcntl
import math
import os
import socket
import tempfile
import time
from dataclasses import dataclass, fields, replace
from typing import Any

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.core import DDSException, InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from flatfloor.core.errors import ConfigError
from flatfloor.ros import graph
from flatfloor.ros.interfaces import TopicSpec, dds_topic_name
from flatfloor.ros.msgs import GRAPH_IDL_TYPES, IDL_TYPES
from flatfloor.ros.typestore import store_name, typestore

__all__ = ["RosSettings", "MODES", "cyclonedds_xml", "Participant", "Publisher", "Subscription", "qos_for",
           "DomainReservation", "PRIVATE_DOMAINS", "check_interface"]

MODES = ("lockstep", "realtime")
MAX_PARTICIPANTS = 32
"""Participants per machine and domain that unicast discovery on loopback probes for."""


@dataclass(frozen=True)
class RosSettings:
    """How the nodes of a run meet and pace themselves (not part of the experiment:
    the same config gives the same lockstep run on any domain or interface).

    Attributes
    ----------
    domain_id : int or None
        DDS domain (ROS_DOMAIN_ID), 0..232; keep to 0..101 or 215..232 on Linux (as ROS
        2 advises: the others use ports in the ephemeral range). None (the default for
        a launch): a private domain, a free one of :data:`PRIVATE_DOMAINS` reserved for
        the launch.
    interface : str or None
        Network interface name (``eth0``) or address to use; None: loopback only.
    namespace : str
        ROS namespace for the relative topic names (default: the root).
    mode : {"lockstep", "realtime"}
        ``lockstep``: the simulator advances only when the command for the tick has
        arrived (deterministic). ``realtime``: paced by the wall clock, as on hardware.
    command_timeout_s : float
        Wall time without a command after which the simulator trips the fail-safe (s).
    startup_timeout_s : float
        Wall time to wait for the plan and the first command before giving up (s).
    realtime_factor : float
        Speed of sim time relative to wall time in ``realtime`` mode and in fail-safe
        (1 = real time).
    cpus : tuple of int or None
        CPUs to pin the node processes to (None: no pinning). On a small virtual
        machine, keeping the loop's processes on one CPU avoids cross-CPU wake-ups,
        which cost more than the work they hand over.
    """

    domain_id: int | None = None
    interface: str | None = None
    namespace: str = ""
    mode: str = "lockstep"
    command_timeout_s: float = 0.5
    startup_timeout_s: float = 120.0
    realtime_factor: float = 1.0
    cpus: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.domain_id is not None and (isinstance(self.domain_id, bool) or not isinstance(self.domain_id, int)
                                           or not 0 <= self.domain_id <= 232):
            raise ConfigError(f"ros.domain_id must be an integer in 0..232 (ROS_DOMAIN_ID), or absent for a private "
                              f"domain, got {self.domain_id!r}")
        if self.mode not in MODES:
            raise ConfigError(f"ros.mode must be one of {MODES}, got {self.mode!r}")
        for name in ("command_timeout_s", "startup_timeout_s", "realtime_factor"):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not number or not (value > 0 and math.isfinite(value)):
                raise ConfigError(f"ros.{name} must be a positive number, got {value!r}")
        if self.interface is not None and (not isinstance(self.interface, str) or not self.interface.strip()
                                           or any(c in self.interface for c in "<>&\"'")):
            raise ConfigError(f"ros.interface must be an interface name (eth0) or an address, got {self.interface!r}")
        if self.cpus is not None:
            if isinstance(self.cpus, (int, str)) or not all(isinstance(c, int) and c >= 0 for c in self.cpus) \
                    or not self.cpus:
                raise ConfigError(f"ros.cpus must be a list of CPU numbers like [0] or [0, 1], got {self.cpus!r}")
            object.__setattr__(self, "cpus", tuple(self.cpus))
        if not isinstance(self.namespace, str) or any(c in self.namespace for c in " <>&\"'"):
            raise ConfigError(f"ros.namespace must be a ROS namespace like '/lab' or '', got {self.namespace!r}")

    @classmethod
    def from_dict(cls, data: dict | None) -> RosSettings:
        """Build from a mapping (a launch file's ``ros:`` section); unknown keys refused."""
        data = dict(data or {})
        allowed = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ConfigError(f"ros: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
        for name in ("command_timeout_s", "startup_timeout_s", "realtime_factor"):
            if isinstance(data.get(name), int) and not isinstance(data.get(name), bool):
                data[name] = float(data[name])
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def private(self) -> bool:
        """True if no domain was chosen: the launch reserves a private one."""
        return self.domain_id is None

    def with_(self, **changes) -> RosSettings:
        """A copy with some fields changed (None values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def topic_name(self, spec: TopicSpec) -> str:
        """The DDS topic of ``spec`` in this namespace."""
        return dds_topic_name(spec.name, self.namespace)


def _is_address(text: str) -> bool:
    return (text.count(".") == 3 and all(part.isdigit() for part in text.split("."))) or ":" in text


def cyclonedds_xml(settings: RosSettings) -> str:
    """The Cyclone DDS configuration for ``settings``: loopback only (multicast off,
    unicast discovery of up to :data:`MAX_PARTICIPANTS` participants on 127.0.0.1)
    unless an interface is named, in which case Cyclone's defaults (multicast
    discovery) apply on that interface only."""
    if settings.interface is None:
        general = ('<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>'
                   "<AllowMulticast>false</AllowMulticast>")
        discovery = ("<ParticipantIndex>auto</ParticipantIndex>"
                     f"<MaxAutoParticipantIndex>{MAX_PARTICIPANTS}</MaxAutoParticipantIndex>"
                     '<Peers><Peer address="127.0.0.1"/></Peers>')
    else:
        attr = "address" if _is_address(settings.interface) else "name"
        general = f'<Interfaces><NetworkInterface {attr}="{settings.interface}"/></Interfaces>'
        discovery = "<ParticipantIndex>auto</ParticipantIndex>"
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<CycloneDDS xmlns="https://cdds.io/config">\n'
        '  <Domain id="any">\n'
        f"    <General>{general}</General>\n"
        f"    <Discovery>{discovery}</Discovery>\n"
        "  </Domain>\n"
        "</CycloneDDS>\n"
    )


def qos_for(profile: str, *, reader: bool, typehash: str | None = None, ignore_local: bool = False) -> Qos:
    """Cyclone QoS of a ROS 2 profile (see :mod:`flatfloor.ros.interfaces`); readers
    keep all samples. ``typehash`` goes into USER_DATA as rmw_cyclonedds does;
    ``ignore_local`` makes a reader skip its own participant's samples."""
    if profile == "default":
        durability, depth = Policy.Durability.Volatile, 10
    elif profile == "latched":
        durability, depth = Policy.Durability.TransientLocal, 1
    elif profile == "rosout":
        durability, depth = Policy.Durability.TransientLocal, 1000
    else:
        raise ConfigError(f"unknown QoS profile {profile!r}; profiles: default, latched, rosout")
    history = Policy.History.KeepAll if reader else Policy.History.KeepLast(depth)
    policies = [
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        durability,
        history,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if typehash:
        policies.append(Policy.Userdata(f"typehash={typehash};".encode()))
    if ignore_local:
        policies.append(Policy.IgnoreLocal.Participant)
    return Qos(*policies)


_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
_DOMAINS: dict[int, tuple[Domain, str]] = {}


PRIVATE_DOMAINS = tuple(range(232, 214, -1)) + tuple(range(101, 0, -1))
"""Domains a private launch picks from, in order: 232..215 first (ports above Linux's
ephemeral range, and domains a ROS 2 user rarely picks), then 101..1; never 0."""


class DomainReservation:
    """A DDS domain held for one launch: an exclusive lock on a file per domain (in
    ``$TMPDIR/flatfloor-dds-<uid>/``), released by :meth:`release` or when the process
    ends (the kernel drops the lock), so no stale reservation outlives a crash.

    ``RosSettings.domain_id`` given: that domain (the user's choice), locked if free
    so that private launches avoid it, used anyway if not (the foreign-publisher watch
    guards it). Not given: the first free domain of :data:`PRIVATE_DOMAINS`.
    """

    def __init__(self, settings: RosSettings, *, lock_dir: str | os.PathLike | None = None) -> None:
        self.lock_dir = os.path.join(lock_dir or tempfile.gettempdir(), f"flatfloor-dds-{os.getuid()}")
        os.makedirs(self.lock_dir, exist_ok=True)
        self._fd: int | None = None
        if settings.domain_id is not None:
            self.domain_id = settings.domain_id
            self._try_lock(settings.domain_id)
            return
        avoid = environment_domain()
        for domain in PRIVATE_DOMAINS:
            if domain != avoid and self._try_lock(domain):
                self.domain_id = domain
                return
        raise ConfigError(f"no free private DDS domain: all of {len(PRIVATE_DOMAINS)} are held by other flatfloor "
                          f"launches (locks in {self.lock_dir}); give ros.domain_id (--domain-id) explicitly")

    def _try_lock(self, domain: int) -> bool:
        fd = os.open(os.path.join(self.lock_dir, f"domain-{domain}.lock"), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        os.set_inheritable(fd, False)
        self._fd = fd
        return True

    @property
    def held(self) -> bool:
        """Whether this process holds the domain's lock."""
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def check_interface(settings: RosSettings) -> None:
    """Refuse an ``interface`` this machine does not have, before any DDS participant
    exists (Cyclone would fail in every node with a traceback)."""
    name = settings.interface
    if name is None:
        return
    names = [n for _, n in socket.if_nameindex()]
    if _is_address(name):
        family = socket.AF_INET6 if ":" in name else socket.AF_INET
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as s:
                s.bind((name, 0))
        except OSError as exc:
            raise ConfigError(f"ros.interface {name!r} (--interface): no interface of this machine has that address "
                              f"({exc.strerror}); interfaces: {', '.join(names)}") from None
    elif name not in names:
        raise ConfigError(f"ros.interface {name!r} (--interface): no such network interface on this machine; "
                          f"interfaces: {', '.join(names)} (or give an address, or leave it out for loopback only)")


def _domain(settings: RosSettings) -> Domain:
    """The process's Cyclone domain for ``settings`` (created once per domain id: Cyclone
    holds one configuration per domain and process)."""
    if settings.domain_id is None:
        raise ConfigError("ros.domain_id is not set (private): a participant needs a concrete DDS domain; a launch "
                          "reserves one (DomainReservation), a single node takes --domain-id or $ROS_DOMAIN_ID")
    xml = cyclonedds_xml(settings)
    known = _DOMAINS.get(settings.domain_id)
    if known is None:
        _DOMAINS[settings.domain_id] = known = (Domain(settings.domain_id, xml), xml)
    elif known[1] != xml:
        raise ConfigError(f"DDS domain {settings.domain_id} is already configured differently in this process "
                          "(another interface); use one ros.interface per domain and process")
    return known[0]


class Participant:
    """One DDS participant per process, on the settings' domain and configuration,
    with a wait set over its subscriptions.

    Parameters
    ----------
    name : str
        Node name: on the ROS graph (``ros_discovery_info``) and in logs.
    settings : RosSettings
    node : bool
        Announce a ROS node of this name (False: a bare participant, e.g. a watcher).
    run_token : str, optional
        The launch's token for USER_DATA (default: ``$FLATFLOOR_RUN_TOKEN``, which the
        launcher sets for its nodes); see :mod:`flatfloor.ros.graph`.
    """

    def __init__(self, name: str, settings: RosSettings, *, node: bool = True, run_token: str | None = None) -> None:
        self.name = name
        self.settings = settings
        self._domain = _domain(settings)
        assert settings.domain_id is not None  # _domain refused None
        token = run_token if run_token is not None else os.environ.get(graph.RUN_TOKEN_ENV)
        self.dp = DomainParticipant(settings.domain_id, qos=Qos(Policy.Userdata(graph.participant_user_data(token))))
        self._triggers = WaitSet(self.dp)   # subscriptions that wake the node
        self._everything = WaitSet(self.dp)  # all subscriptions (while waiting for an input)
        self._topics: dict[str, Topic] = {}
        self.readers: list[bytes] = []  # GIDs of this node's readers and writers (ros_discovery_info)
        self.writers: list[bytes] = []
        info_writer = Publisher(self, graph.DISCOVERY_TOPIC, graph.DISCOVERY_TYPE, "latched", announce=False)
        self.graph = graph.DiscoveryInfo(self, info_writer, graph.ros_node_name(name) if node else None,
                                         settings.namespace)

    @property
    def gid(self) -> bytes:
        """The participant's GID (its DDS GUID, 16 bytes)."""
        return graph.gid_of(self.dp)

    def _added(self, kind: str, entity) -> None:
        """Note a new reader or writer of this node and re-announce the node."""
        (self.readers if kind == "reader" else self.writers).append(graph.gid_of(entity))
        self.graph.publish()

    def topic(self, dds_name: str, msgtype: str) -> Topic:
        """The DDS topic ``dds_name`` of ROS type ``msgtype`` (created once)."""
        if dds_name not in self._topics:
            try:
                idl = IDL_TYPES[msgtype] if msgtype in IDL_TYPES else GRAPH_IDL_TYPES[msgtype]
            except KeyError:
                raise ConfigError(f"no DDS type for ROS type {msgtype!r}") from None
            self._topics[dds_name] = Topic(self.dp, dds_name, idl)
        return self._topics[dds_name]

    def publisher(self, spec: TopicSpec) -> Publisher:
        return Publisher(self, self.settings.topic_name(spec), spec.msgtype, spec.qos)

    def subscription(self, spec: TopicSpec, *, ignore_local: bool = False, wake: bool = True) -> Subscription:
        """A subscription to ``spec``; ``wake=False`` leaves it out of :meth:`wait`
        (but not of ``wait(everything=True)``), so a node wakes once per tick, on the
        topic that completes it, rather than on every input."""
        sub = Subscription(self, self.settings.topic_name(spec), spec.msgtype, spec.qos, ignore_local=ignore_local)
        self.attach(sub, wake=wake)
        return sub

    def attach(self, sub: Subscription, *, wake: bool = True) -> None:
        """Let ``sub`` end :meth:`wait` (for subscriptions made by hand)."""
        if wake:
            self._triggers.attach(sub.condition)
        self._everything.attach(sub.condition)

    def wait(self, timeout_s: float, *, everything: bool = False) -> bool:
        """Block until a waking subscription (any, with ``everything``) has data, or
        ``timeout_s`` passes; True if woken."""
        ws = self._everything if everything else self._triggers
        return ws.wait(max(0, int(timeout_s * 1e9))) > 0

    def wake(self) -> None:
        """Make a pending or the next :meth:`wait` return (e.g. from a signal handler)."""
        self._triggers.set_trigger(True)
        self._everything.set_trigger(True)

    def clear_wake(self) -> None:
        self._triggers.set_trigger(False)
        self._everything.set_trigger(False)


class Publisher:
    """Publishes rosbags message objects of one type on one DDS topic."""

    def __init__(self, participant: Participant, dds_name: str, msgtype: str, profile: str,
                 *, announce: bool = True) -> None:
        store = typestore()
        self.dds_name = dds_name
        self.msgtype = msgtype
        self._store_name = store_name(msgtype)
        topic = participant.topic(dds_name, msgtype)
        self._writer = DataWriter(participant.dp, topic, qos=qos_for(profile, reader=False,
                                                                      typehash=_typehash(msgtype)))
        self._serialize = store.serialize_cdr
        self._checked_at = -1e9
        self._has_readers = False
        if announce:
            participant._added("writer", self._writer)

    def publish(self, msg) -> None:
        """Serialise ``msg`` (rosbags, CDR) and write it."""
        self.publish_raw(bytes(self._serialize(msg, self._store_name)))

    def publish_raw(self, data: bytes) -> None:
        """Write already serialised CDR (with its 4-byte encapsulation header)."""
        if len(data) % 4:
            data = data + b"\0" * (4 - len(data) % 4)
        ret = ddspy_write(self._writer._ref, data)
        if ret < 0:
            raise DDSException(ret, f"writing on {self.dds_name}")

    @property
    def matched(self) -> int:
        """Readers currently matched."""
        return len(self._writer.get_matched_subscriptions())

    @property
    def has_readers(self) -> bool:
        """Whether any reader is matched (re-checked at most every 0.5 s), so that a
        node can skip building samples nobody takes."""
        now = time.monotonic()
        if now >= self._checked_at + 0.5:
            self._has_readers = self.matched > 0
            self._checked_at = now
        return self._has_readers

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Block until every matched reliable reader acknowledged all samples."""
        try:
            return bool(self._writer.wait_for_acks(int(timeout_s * 1e9)))
        except (DDSException, AttributeError):  # cyclonedds 11's timeout branch raises AttributeError
            return False


class Subscription:
    """Takes samples of one DDS topic, decoded to rosbags message objects."""

    def __init__(self, participant: Participant, dds_name: str, msgtype: str, profile: str,
                 *, ignore_local: bool = False) -> None:
        self.dds_name = dds_name
        self.msgtype = msgtype
        self._store_name = store_name(msgtype)
        topic = participant.topic(dds_name, msgtype)
        qos = qos_for(profile, reader=True, typehash=_typehash(msgtype), ignore_local=ignore_local)
        self._reader = DataReader(participant.dp, topic, qos=qos)
        self.condition = ReadCondition(self._reader, _ANY)
        self._deserialize = typestore().deserialize_cdr
        participant._added("reader", self._reader)

    def take_raw(self, n: int = 512) -> list[bytes]:
        """Serialised samples waiting (valid data only), oldest first."""
        ret = ddspy_take(self._reader._ref, _ANY, n)
        if isinstance(ret, int):
            raise DDSException(ret, f"taking from {self.dds_name}")
        return [data for data, info in ret if info.valid_data]

    def take(self, n: int = 512) -> list:
        """Decoded samples waiting, oldest first."""
        return [self._deserialize(data, self._store_name) for data in self.take_raw(n)]

    @property
    def matched(self) -> int:
        """Writers currently matched."""
        return len(self._reader.get_matched_publications())


_HASHES: dict[str, str] = {}


def _typehash(msgtype: str) -> str | None:
    """RIHS01 hash of a message type (what ROS 2 Iron+ puts in USER_DATA); None for
    service types, whose hash covers the whole service."""
    if "/srv/" in msgtype:
        return None
    if msgtype not in _HASHES:
        _HASHES[msgtype] = typestore().hash_rihs01(msgtype)
    return _HASHES[msgtype]


def environment_domain() -> int | None:
    """``ROS_DOMAIN_ID`` from the environment, if set and valid."""
    value = os.environ.get("ROS_DOMAIN_ID")
    return int(value) if value and value.isdigit() else None
