"""The two places the nodes reach past rclpy's public API, kept here and nowhere else.

Both serve the ``/clock`` flood: Gazebo's bridge, and the sim node when free-running, publish
``/clock`` every physics step (thousands of messages a wall second), and rclpy's public way to
follow it (the node's time source: a Python callback per message) costs about half a core per
node. rclpy has no public API for either of these:

* :func:`time_source`: ``Node._time_source``, the node's :class:`rclpy.time_source.TimeSource`,
  to detach it from the node (it would subscribe ``/clock``) while it keeps driving the node's
  clock through its public ``clock_callback`` (sim time then set from a message read on demand);
* :func:`take_all`: ``Subscription.handle.take_message``, taking the messages a never-spun
  subscription has queued (rclpy only hands them to an executor's callback).

:func:`check` verifies both on the running rclpy release and names the one that is gone;
``tests/test_ros_nodes.py`` runs it under every distribution the project supports (Kilted in
``.venv``, Jazzy in ``.venv-jazzy``), so a release that removes one fails there by name before a
node does. Everything else the nodes use is public rclpy (the parameters given to a node are read
with ``automatically_declare_parameters_from_overrides``, see :mod:`marsnav_ros.common`; the
publishers of a topic with ``Node.get_publishers_info_by_topic``).
"""

from __future__ import annotations

from typing import Any

TIME_SOURCE_ATTRIBUTE = "_time_source"
"""``rclpy.node.Node._time_source``."""
TAKE_MESSAGE_ATTRIBUTE = "take_message"
"""``rclpy.subscription.Subscription.handle.take_message`` (the C extension's subscription)."""


class PrivateApiGone(RuntimeError):
    """rclpy no longer has a private attribute the nodes rely on."""


def _rclpy_version() -> str:
    try:
        from importlib.metadata import version

        return version("rclpy")
    except Exception:  # noqa: BLE001 - only for the message
        return "this release"


def _gone(what: str) -> PrivateApiGone:
    return PrivateApiGone(f"rclpy {_rclpy_version()} has no {what}, which marsnav_ros.rclpy_private relies "
                          "on (the /clock read on demand); port that module to this release")


def time_source(node: Any) -> Any:
    """The node's time source (``node._time_source``); :class:`PrivateApiGone` naming the
    attribute when this rclpy has none, or one without ``detach_node``/``clock_callback``."""
    source = getattr(node, TIME_SOURCE_ATTRIBUTE, None)
    if source is None:
        raise _gone(f"Node.{TIME_SOURCE_ATTRIBUTE}")
    for method in ("detach_node", "clock_callback"):
        if not callable(getattr(source, method, None)):
            raise _gone(f"Node.{TIME_SOURCE_ATTRIBUTE}.{method}")
    return source


def take_all(subscription: Any, msg_type: type) -> list[tuple[Any, dict[str, Any]]]:
    """Every message queued in a never-spun subscription, oldest first, each with its message
    info (``subscription.handle.take_message``)."""
    handle = subscription.handle
    take = getattr(handle, TAKE_MESSAGE_ATTRIBUTE, None)
    if take is None:
        raise _gone(f"Subscription.handle.{TAKE_MESSAGE_ATTRIBUTE}")
    taken = []
    with handle:
        while True:
            message = take(msg_type, False)
            if message is None:
                return taken
            taken.append(message)


def check(node: Any, subscription: Any) -> None:
    """Both private attributes on this rclpy (``node``: any node, ``subscription``: any of its
    subscriptions); :class:`PrivateApiGone` naming the first one missing."""
    time_source(node)
    if getattr(subscription.handle, TAKE_MESSAGE_ATTRIBUTE, None) is None:
        raise _gone(f"Subscription.handle.{TAKE_MESSAGE_ATTRIBUTE}")
