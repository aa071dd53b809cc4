"""What the three nodes share: parameter declaration and a main loop with a clean shutdown.

The shutdown path is why this exists. rclpy's default signal handler shuts the context down on
SIGINT/SIGTERM, after which nothing can be published; but DiffDrive holds the last command
forever, so ``motion_command`` must publish a zero Twist *before* the context goes. We take the
signals ourselves, leave the spin loop, let the node say goodbye, then shut down.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from marsnav.deploy.params import CONFIG_DEFAULTS


def declare_parameters(node: Node, defaults: dict[str, Any]) -> dict[str, Any]:
    """Declare the node's run parameters and every system-configuration setting (dotted keys,
    :data:`marsnav.deploy.params.CONFIG_DEFAULTS`) with their defaults; return the values in
    effect. Settings take any type here (a YAML ``1`` for a float): the configuration checks
    them and names the key of a wrong one."""
    for name, value in defaults.items():
        node.declare_parameter(name, value)
    for name, value in CONFIG_DEFAULTS.items():
        node.declare_parameter(name, value, ParameterDescriptor(dynamic_typing=True))
    return {name: node.get_parameter(name).value for name in (*defaults, *CONFIG_DEFAULTS)}


class StopRequest:
    """Set by SIGINT/SIGTERM; polled by the spin loop."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, _frame: Any) -> None:
        self.signal = signum

    def __bool__(self) -> bool:
        return self.signal is not None


def run(name: str, make_node: Callable[[], Node], args: list[str] | None = None,
        loop: Callable[[Node, StopRequest], None] | None = None) -> int:
    """Init rclpy, build the node, spin until a signal (or ``loop`` returns), shut down cleanly.

    A ``ValueError``/``FileNotFoundError`` while building the node (bad parameter, missing
    model file) is printed with the node's name and gives exit status 2.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    # Ours until the process exits: a second signal during the shutdown must not cut it short.
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)
    node: Node | None = None
    try:
        try:
            node = make_node()
        except (ValueError, FileNotFoundError) as error:
            print(f"{name}: error: {error}", file=sys.stderr, flush=True)
            return 2
        if loop is not None:
            try:
                loop(node, stop)
            except TimeoutError as error:
                print(f"{name}: error: {error}", file=sys.stderr, flush=True)
                return 3
        else:
            while not stop and rclpy.ok():
                rclpy.spin_once(node, timeout_sec=0.1)
        on_shutdown = getattr(node, "on_shutdown", None)
        if on_shutdown is not None:
            on_shutdown(stop.signal)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
