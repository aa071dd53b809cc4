"""What the nodes share: parameters, sim time read on demand, and a main loop that always stops.

* :func:`declare_parameters` declares a node's run parameters and the whole system
  configuration, and refuses by name a parameter the node does not declare (rclpy would ignore
  it silently).
* :func:`publishers_of`: the ``(node, namespace)`` of every publisher of a topic, for the guard
  of the command topics (:mod:`marsnav.deploy.graph_guard`).
* :class:`PolledClock`: under ``use_sim_time`` the node's clock follows ``/clock``, read when the
  node needs the time instead of in a Python callback per message. Gazebo's bridge, and the sim
  node when free-running, publish ``/clock`` every physics step (5000 messages per wall second
  at 10x real time); rclpy's own time source would run a callback for each, about half a core
  per node.
* :func:`run`: rclpy's default signal handler shuts the context down on SIGINT/SIGTERM, after
  which nothing can be published; but DiffDrive holds the last command forever, so a node must
  be able to publish a zero Twist *before* the context goes. We take the signals ourselves,
  leave the spin loop, let the node say goodbye (also after any exception: ``finally``), then
  shut down.

The only private rclpy the nodes use lives in :mod:`marsnav_ros.rclpy_private` (the time source
and ``take_message``, both for the ``/clock`` flood).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg

from marsnav.deploy.graph_guard import PublisherGuard, check_allowed
from marsnav.deploy.params import CONFIG_DEFAULTS, TOPICS, check_declared
from marsnav_ros.rclpy_private import take_all, time_source

POLL_PERIOD_S = 0.01
"""Wall seconds between two reads of ``/clock`` by a node that acts on time (timers, watchdogs):
0.1 s of sim time at 10x real time, well inside the 0.2 s command grace."""


def declare_parameters(node: Node, defaults: dict[str, Any]) -> dict[str, Any]:
    """Declare the node's run parameters and every system-configuration setting (dotted keys,
    :data:`marsnav.deploy.params.CONFIG_DEFAULTS`) with their defaults; return the values in
    effect. Settings take any type here (a YAML ``1`` for a float): the configuration checks
    them and names the key of a wrong one. A parameter given to the node (``-p``, a parameters
    file) that it does not declare raises ``ValueError`` naming it and its replacement."""
    for name, value in defaults.items():
        node.declare_parameter(name, value)
    for name, value in CONFIG_DEFAULTS.items():
        node.declare_parameter(name, value, ParameterDescriptor(dynamic_typing=True))
    given = given_parameters(node)
    check_declared(node.get_name(), given, [name for name in given if node.has_parameter(name)])
    return {name: node.get_parameter(name).value for name in (*defaults, *CONFIG_DEFAULTS)}


def given_parameters(node: Node) -> list[str]:
    """The names of every parameter given to ``node`` (``-p``, parameters files, its own section
    or ``/**``), declared or not. rclpy keeps a node's overrides to itself and ignores those
    never declared; its public way to see them is a node that declares every override it is
    given: a short-lived twin of ``node`` (same name and namespace, so the same overrides apply,
    no services, no rosout, not on sim time: it never subscribes ``/clock``)."""
    twin = rclpy.create_node(node.get_name(), namespace=node.get_namespace(), context=node.context,
                             automatically_declare_parameters_from_overrides=True,
                             start_parameter_services=False, enable_rosout=False,
                             parameter_overrides=[Parameter("use_sim_time", value=False)])
    try:
        return list(twin.list_parameters([], 0).names)
    finally:
        twin.destroy_node()


def command_guard(node: Node, params: dict[str, Any]) -> PublisherGuard:
    """Who may publish on the command topics, from the node's ``cmd_vel_publishers`` and
    ``stop_publishers`` parameters (names relative to the node's namespace)."""
    return PublisherGuard({TOPICS["cmd_vel"]: check_allowed(params["cmd_vel_publishers"], "cmd_vel_publishers"),
                           TOPICS["stop_cmd_vel"]: check_allowed(params["stop_publishers"], "stop_publishers")},
                          node.get_namespace())


def publishers_of(node: Node) -> Callable[[str], list[tuple[str, str, tuple[int, ...]]]]:
    """``topic -> [(node name, namespace, gid), ...]``: the publishers of a topic the node's
    participant has discovered (rclpy's ``get_publishers_info_by_topic``)."""
    def publishers(topic: str) -> list[tuple[str, str, tuple[int, ...]]]:
        return [(info.node_name, info.node_namespace, tuple(info.endpoint_gid))
                for info in node.get_publishers_info_by_topic(topic)]
    return publishers


def steady_clock() -> Clock:
    """A wall clock for timers that must run whatever sim time does (polling it, for one)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def detach_clock(node: Node) -> Any:
    """Stop rclpy's time source of ``node`` from subscribing ``/clock`` (its subscription would
    wake the executor for every message); the node's clock stays on ROS time under
    ``use_sim_time``, at the last time set. Returns the time source."""
    source = time_source(node)
    source.detach_node()
    return source


def unread(*_args: Any) -> None:
    """The callback of a :func:`reader_node`'s subscriptions: never called (that node is never
    spun; :func:`take_all` reads its queue)."""


def reader_node(node: Node, suffix: str, context: rclpy.Context | None = None) -> Node:
    """A second node in ``node``'s process that no executor spins: its subscriptions only
    queue messages (in the middleware, no Python per message) for :func:`take_all`. It lives
    in ``node``'s context (DDS participant) unless another is given."""
    return rclpy.create_node(f"{node.get_name()}_{suffix}", context=context or node.context,
                             use_global_arguments=False, start_parameter_services=False, enable_rosout=False)


class PolledClock:
    """The node's ROS clock under ``use_sim_time``, set from the newest ``/clock`` message when
    :meth:`poll` (or :meth:`now_s`) is called; timers and jump callbacks on the node's clock work
    as usual, at the resolution of the polling. Without ``use_sim_time`` it is the node's wall
    clock. Until the first ``/clock`` message the node's sim time reads 0, which is no time at
    all: :attr:`started` says whether there is one (a node acting on an input at "t = 0" while
    the simulator is at t = 20 s would book the 19 cycles in between as missed).

    The ``/clock`` messages wait in a depth-1 reader of a second node in the process that no
    executor spins (``<node>_clock``): Fast DDS keeps the newest, no Python runs per message.
    That node has a DDS participant of its own (a second rclpy context): thousands of clock
    messages a second can overflow a participant's shared-memory port when the process is not
    scheduled for a moment, and a reliable topic (the pose, the commands) sharing that port
    would then stall until the lost sample is repaired (a heartbeat later, in order).

    Args:
        node: the node whose clock to drive; its own time source stops following ``/clock``.
        poll_period_s: poll this often (wall seconds) from a timer; ``None``: only on demand.
        on_poll: called after each timed poll (a watchdog's check).
    """

    def __init__(self, node: Node, poll_period_s: float | None = None,
                 on_poll: Callable[[], None] | None = None) -> None:
        self._node = node
        self._on_poll = on_poll
        self._reader: Node | None = None
        self._subscription = None
        self.sim_time = bool(node.get_parameter("use_sim_time").value)
        self.started = not self.sim_time
        """True once the clock has a time: a first ``/clock`` came (always, without sim time)."""
        self._context: rclpy.Context | None = None
        if self.sim_time:
            self._source = detach_clock(node)  # set by its clock_callback from here on
            self._context = rclpy.Context()
            rclpy.init(args=[], context=self._context, signal_handler_options=SignalHandlerOptions.NO)
            self._reader = reader_node(node, "clock", self._context)
            self._subscription = self._reader.create_subscription(
                ClockMsg, TOPICS["clock"], unread, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        if poll_period_s is not None:
            node.create_timer(poll_period_s, self._timed_poll, clock=steady_clock())

    def poll(self) -> None:
        """Set the node's clock to the newest ``/clock`` message, if one came since the last poll."""
        if self._subscription is None:
            return
        taken = take_all(self._subscription, ClockMsg)  # depth 1: the newest, if any
        if taken:
            self.started = True
            self._source.clock_callback(taken[-1][0])

    def now_s(self) -> float:
        """The node's time (sim time under ``use_sim_time``), freshly polled (s)."""
        self.poll()
        return self._node.get_clock().now().nanoseconds / 1e9

    def _timed_poll(self) -> None:
        self.poll()
        if self._on_poll is not None:
            self._on_poll()

    def destroy(self) -> None:
        if self._reader is not None:
            self._reader.destroy_node()
            self._reader = None
        if self._context is not None:
            self._context.try_shutdown()
            self._context = None


class StopRequest:
    """Set by SIGINT/SIGTERM; polled by the spin loop."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, _frame: Any) -> None:
        self.signal = signum

    def __bool__(self) -> bool:
        return self.signal is not None


def one_line(error: BaseException) -> str:
    """An exception as one line (its type unless it is an ordinary usage error)."""
    text = " ".join(str(error).split()) or repr(error)
    return text if isinstance(error, (ValueError, FileNotFoundError, TimeoutError)) else \
        f"{type(error).__name__}: {text}"


def run(name: str, make_node: Callable[[], Node], args: list[str] | None = None,
        loop: Callable[[Node, StopRequest], None] | None = None) -> int:
    """Init rclpy, build the node, spin until a signal (or ``loop`` returns), shut down cleanly.

    Exit status: 0 after a signal or a finished loop; 2 for a bad parameter, a refused world or
    a missing file while building the node; 3 for a ``TimeoutError`` of the loop (the graph did
    not come up); 1 for any other exception (printed as one line, never a traceback). The node's ``on_shutdown``
    runs in every case once the node exists (``finally``: a zero Twist is sent).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    # Ours until the process exits: a second signal during the shutdown must not cut it short.
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)
    node: Node | None = None
    code = 0
    try:
        try:
            node = make_node()
        except (ValueError, FileNotFoundError, ParameterException) as error:
            print(f"{name}: error: {one_line(error)}", file=sys.stderr, flush=True)
            return 2
        except Exception as error:  # noqa: BLE001 - a bug, still one line
            print(f"{name}: error: {one_line(error)}", file=sys.stderr, flush=True)
            return 1
        try:
            if loop is not None:
                loop(node, stop)
            else:
                while not stop and rclpy.ok():
                    rclpy.spin_once(node, timeout_sec=0.1)
        except TimeoutError as error:
            print(f"{name}: error: {one_line(error)}", file=sys.stderr, flush=True)
            code = 3
        except Exception as error:  # noqa: BLE001 - any failure: stop the rover, say it in one line
            print(f"{name}: error: {one_line(error)}", file=sys.stderr, flush=True)
            code = 1
        finally:
            on_shutdown = getattr(node, "on_shutdown", None)
            if on_shutdown is not None:
                try:
                    on_shutdown(stop.signal)
                except Exception as error:  # noqa: BLE001 - the exit status says enough already
                    print(f"{name}: error during shutdown: {one_line(error)}", file=sys.stderr, flush=True)
                    code = code or 1
        return code
    finally:
        if node is not None:
            clock = getattr(node, "clock", None)
            if isinstance(clock, PolledClock):
                clock.destroy()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
