"""Gazebo's PosePublisher system, emulated for the model pose.

gz-sim publishes in ``PostUpdate`` once the sim time is at least one period past the last
publication (the first at ``t = period``, since the clock of the last publication starts at 0),
on ``/model/<name>/pose``; a top-level model's own pose is included only when both
``publish_model_pose`` and ``publish_nested_model_pose`` are true. Time is kept in integer
nanoseconds, as Gazebo does, so that 1 Hz really is every 1 000 000 000 ns.
"""

from __future__ import annotations

from dataclasses import dataclass

from marsnav.sdf.plugins import PosePublisherParams


@dataclass(frozen=True)
class PoseSample:
    """One published model pose: time (s), reference point (m), yaw (rad)."""

    time_s: float
    x_m: float
    y_m: float
    yaw_rad: float


class PosePublisher:
    """Decides, each step, whether a pose goes out, and keeps what went out."""

    def __init__(self, params: PosePublisherParams) -> None:
        self.params = params
        self._last_ns = 0
        self.samples: list[PoseSample] = []

    def due(self, time_ns: int) -> bool:
        diff = time_ns - self._last_ns
        return not (0 < diff < self.params.update_period_ns)

    def publish(self, time_ns: int, x_m: float, y_m: float, yaw_rad: float) -> PoseSample:
        self._last_ns = time_ns
        sample = PoseSample(time_ns * 1e-9, x_m, y_m, yaw_rad)
        self.samples.append(sample)
        return sample

    def next_due_ns(self) -> int:
        """The first time (ns) at which :meth:`due` holds again."""
        return self._last_ns + self.params.update_period_ns

    def skip(self, time_ns: int) -> None:
        """A publication time passed with nothing to publish (the model pose is not selected)."""
        self._last_ns = time_ns

    @property
    def latest(self) -> PoseSample | None:
        return self.samples[-1] if self.samples else None
