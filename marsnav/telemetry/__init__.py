"""Telemetry of the deployed rover: the per-step TXT log and the deliverable plots.

The plots import matplotlib only when they draw, so the ROS nodes, which only write logs, never
load it.
"""

from __future__ import annotations

from marsnav.telemetry.log import COLUMNS, RoverLogWriter, StepRecord, as_arrays, read_log
from marsnav.telemetry.plots import plot_all

__all__ = ["COLUMNS", "RoverLogWriter", "StepRecord", "as_arrays", "plot_all", "read_log"]
