"""Telemetry of the deployed rover: the per-step TXT log and the deliverable plots.

``plot_all`` is imported lazily so that the ROS nodes, which only write logs, never load
matplotlib.
"""

from __future__ import annotations

from typing import Any

from marsnav.telemetry.log import COLUMNS, RoverLogWriter, StepRecord, as_arrays, read_log

__all__ = ["COLUMNS", "RoverLogWriter", "StepRecord", "as_arrays", "plot_all", "read_log"]


def plot_all(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """See :func:`marsnav.telemetry.plots.plot_all`."""
    from marsnav.telemetry.plots import plot_all as _plot_all

    return _plot_all(*args, **kwargs)
