"""One controller per rover: who may publish on the rover's command topics, without ROS.

DiffDrive executes whatever arrives on ``/rover_blue_cmd_vel``, from whoever sends it: a second
deployment on the same ROS domain, a forgotten ``ros2 topic pub``, a teleop node. Its commands
would drive the rover past the safety filter, and the sim would book them as the controller's
(Jazzy's message info does not carry the publisher). So the nodes that stand between the
commands and the wheels (the ``sim`` node, which owns the clock, and the ``command_watchdog``)
look at the publishers of the command topics (rclpy's ``Node.get_publishers_info_by_topic``:
node name and namespace of every publisher endpoint) and treat any publisher that is not the
graph's own as a fault: the rover is stopped and held, the publisher named, the node exits 1.

The graph's own publishers, by topic (node parameters ``cmd_vel_publishers`` and
``stop_publishers`` of ``sim`` and ``command_watchdog``):

* ``/rover_blue_cmd_vel``: ``motion_command``, once;
* ``/rover_blue_cmd_vel_stop``: ``command_watchdog``, once.

In a Gazebo setup the ``ros_gz_bridge`` carries both topics ``ROS_TO_GZ``
(``config/bridge_*.yaml``): on the ROS side it only subscribes them, so it is never a
publisher there and is not in the defaults; a bridge configured to publish onto a command topic
(``GZ_TO_ROS``) would be named in the parameter (``parameter_bridge``, or the node name its
launch gives it). A name without a leading ``/`` is relative to the checking node's namespace,
as ROS resolves names; an allowed name may publish once per topic (a second ``motion_command``
on the domain is a second controller). A publisher the middleware knows no node of (a plain DDS
writer) is foreign too, once its node had :data:`UNKNOWN_GRACE_S` to become known.

:func:`foreign_publishers` is the rule; :class:`PublisherGuard` applies it to the topics of a
node, given a function that lists a topic's publishers.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

CMD_VEL_PUBLISHERS = ("motion_command",)
"""Who may publish on ``/rover_blue_cmd_vel`` by default (parameter ``cmd_vel_publishers``)."""
STOP_PUBLISHERS = ("command_watchdog",)
"""Who may publish on ``/rover_blue_cmd_vel_stop`` by default (parameter ``stop_publishers``)."""
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
"""The node name the ROS middleware reports for an endpoint created outside any ROS node (plain
DDS); its namespace is ``_NODE_NAMESPACE_UNKNOWN_``."""
UNKNOWN_NAMESPACE = "_NODE_NAMESPACE_UNKNOWN_"
UNKNOWN_GRACE_S = 2.0
"""How long (wall s) a publisher may stay without a node before it is foreign. Discovery reports
a new endpoint before the information which node made it (a separate topic of the middleware):
for a moment every new publisher, the graph's own included, has no node. A ROS node's publisher
gets its name within milliseconds and is judged by it; only a writer outside any ROS node stays
nameless."""


@dataclass(frozen=True)
class Publisher:
    """One publisher endpoint of a topic: the node that created it."""

    node: str
    namespace: str
    gid: tuple[int, ...] = field(default=(), compare=False)
    """The endpoint's global id (to follow one nameless endpoint over time)."""

    @property
    def unknown(self) -> bool:
        """No node is known for it (yet): see :data:`UNKNOWN_GRACE_S`."""
        return self.node == UNKNOWN_NODE or self.namespace == UNKNOWN_NAMESPACE

    @property
    def name(self) -> str:
        """The node's fully qualified name (``/ns/node``), or a description of a plain DDS writer."""
        if self.unknown:
            return "a DDS writer outside any ROS node"
        return qualified(self.node, self.namespace)

    def describe(self) -> str:
        if self.unknown:
            return self.name
        return f"{self.name} (node {self.node!r}, namespace {self.namespace!r})"


def qualified(node: str, namespace: str) -> str:
    """``/ns/node`` from a node name and its namespace (``/`` or ``/ns``)."""
    namespace = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{namespace}/{node}"


def resolve(name: str, namespace: str) -> str:
    """An allowed node name as a fully qualified name: as given when it starts with ``/``, else
    relative to ``namespace`` (the checking node's own)."""
    return name if name.startswith("/") else qualified(name, namespace)


def check_allowed(names: Sequence[str], parameter: str) -> tuple[str, ...]:
    """The node names of parameter ``parameter`` if they are a non-empty list of node names (a
    name, or ``/ns/name``); ``ValueError`` naming the parameter otherwise."""
    if isinstance(names, str) or not isinstance(names, Sequence) or not names:
        raise ValueError(f"parameter {parameter} must be a non-empty list of node names, got {names!r}")
    for name in names:
        parts = name[1:].split("/") if isinstance(name, str) and name.startswith("/") else [name]
        if not all(isinstance(p, str) and p and (p[0].isalpha() or p[0] == "_")
                   and all(c.isalnum() or c == "_" for c in p) for p in parts):
            raise ValueError(f"parameter {parameter}: {name!r} is not a ROS node name (letters, digits and "
                             "underscores, optionally /namespace/name)")
    return tuple(names)


def foreign_publishers(publishers: Iterable[tuple[str, str] | tuple[str, str, tuple[int, ...]] | Publisher],
                       allowed: Iterable[str],
                       namespace: str = "/") -> list[Publisher]:
    """The publishers of a command topic that are not the graph's own: every one whose node is
    not in ``allowed`` (names resolved against ``namespace``; one without a node too, see
    :class:`PublisherGuard` for its grace), and every publisher of an allowed node beyond its
    first (a second ``motion_command`` is a second controller). In the order given; empty when
    the topic has only its own publishers (or none). ``publishers``: ``(node, namespace)`` or
    ``(node, namespace, gid)``."""
    own = {resolve(name, namespace) for name in allowed}
    seen: Counter[str] = Counter()
    foreign = []
    for entry in publishers:
        publisher = entry if isinstance(entry, Publisher) else Publisher(*entry)
        name = publisher.name
        if name in own:
            seen[name] += 1
            if seen[name] == 1:
                continue
        foreign.append(publisher)
    return foreign


class ForeignPublisher(RuntimeError):
    """A command topic has a publisher that is not the graph's own."""

    def __init__(self, topic: str, foreign: Sequence[Publisher], allowed: Sequence[str]) -> None:
        self.topic = topic
        self.publishers = tuple(foreign)
        names = "; ".join(p.describe() for p in foreign)
        super().__init__(f"foreign publisher on {topic}: {names}; only {', '.join(allowed)} may publish "
                         "there (one controller per rover): the rover is stopped")


class PublisherGuard:
    """The command topics of a node and who may publish on each.

    A publisher without a node (:attr:`Publisher.unknown`) is foreign only once it has had no
    node for :data:`UNKNOWN_GRACE_S` (``unknown_grace_s``) of ``clock`` time: discovery names
    every new publisher's node a moment after the publisher itself.

    Args:
        allowed: topic -> the node names allowed to publish on it.
        namespace: the checking node's namespace (relative names resolve against it).
        unknown_grace_s: see above.
        clock: wall seconds (``time.monotonic``).
    """

    def __init__(self, allowed: Mapping[str, Sequence[str]], namespace: str = "/", *,
                 unknown_grace_s: float = UNKNOWN_GRACE_S, clock: Callable[[], float] = time.monotonic) -> None:
        self.allowed = {topic: tuple(names) for topic, names in allowed.items()}
        self.namespace = namespace
        self.unknown_grace_s = unknown_grace_s
        self._clock = clock
        self._nameless_since: dict[tuple[str, tuple[int, ...]], float] = {}

    def check(self, publishers_of: Callable[[str], Iterable[tuple[str, str] | Publisher]]) -> None:
        """Raise :class:`ForeignPublisher` for the first topic with a publisher not its own
        (``publishers_of(topic)``: that topic's publishers, as ``(node, namespace[, gid])``)."""
        now = self._clock()
        nameless: dict[tuple[str, tuple[int, ...]], float] = {}
        for topic, names in self.allowed.items():
            foreign = []
            for publisher in foreign_publishers(publishers_of(topic), names, self.namespace):
                if publisher.unknown:
                    key = (topic, publisher.gid)
                    nameless[key] = self._nameless_since.get(key, now)
                    if now - nameless[key] < self.unknown_grace_s:
                        continue  # its node may not be known yet
                foreign.append(publisher)
            if foreign:
                self._nameless_since = nameless
                raise ForeignPublisher(topic, foreign, [resolve(n, self.namespace) for n in names])
        self._nameless_since = nameless
