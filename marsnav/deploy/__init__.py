"""Deployment: one episode through the real ROS 2 graph (``marsnav deploy``) and its plots.

``run_deployment`` is imported lazily: ``marsnav plot`` must not need colcon or rclpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from marsnav.deploy.orchestrator import DeploymentResult

__all__ = ["run_deployment"]


def run_deployment(*args: Any, **kwargs: Any) -> DeploymentResult:
    """See :func:`marsnav.deploy.orchestrator.run_deployment`."""
    from marsnav.deploy.orchestrator import run_deployment as _run

    return _run(*args, **kwargs)
