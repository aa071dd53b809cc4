"""The shapes of object the closed loop plugs together: policies, filters, controllers, plants.

One module of protocols (and the one command type plants execute), imported by every fidelity.
It imports numpy only, so the deployed path (ROS nodes, ``.npz`` policies) stays torch-free.
Shapes: ``N`` rovers, ``k`` boulders; metres, radians, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from marsnav.env.scenario import ScenarioBatch

FloatArray = NDArray[np.float64]
Rows = NDArray[np.intp]
"""Indices of the rovers of a batch a call acts on (the live episodes)."""


class Policy(Protocol):
    """Maps observations to directions (the action; its norm does not matter)."""

    observation_names: tuple[str, ...]
    """The observation layout it reads (:mod:`marsnav.env.observation`)."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.floating]:
        """``obs`` ``(N, len(observation_names))`` float32 → directions ``(N, 2)``."""
        ...


class VelocityFilter(Protocol):
    """A safety filter (e.g. :class:`marsnav.safety.CBFFilter`)."""

    guarded_radius_m: float
    """Radius around each boulder centre the reference point is kept out of."""

    def filter(self, position: FloatArray, boulders: FloatArray, w_nom: FloatArray) -> FloatArray:
        """``position (N, 2)``, ``boulders (N, k, 2)``, ``w_nom (N, 2)`` → ``w* (N, 2)`` (m/s)."""
        ...

    def certified_speed(self, position: FloatArray, boulders: FloatArray, heading: FloatArray) -> FloatArray:
        """Largest speed ``s ≤ v`` for which the motion ``s·heading`` (unit, ``(N, 2)``)
        satisfies every constraint; ``(N,)`` m/s, 0 where none does."""
        ...

    def to_dict(self) -> dict[str, float | str]:
        """Constructor arguments, JSON-able."""
        ...


class Controller(Protocol):
    """Turns a safe velocity into a differential-drive command (:class:`marsnav.controllers.HeadingController`)."""

    certified: bool
    """True: drive at the certified speed along the heading (needs the filter's bound)."""

    def command_batch(self, yaw_rad: FloatArray, velocity_m_s: FloatArray,
                      certified_speed_m_s: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """``yaw (N,)``, ``w* (N, 2)`` → ``(linear (N,) m/s, angular (N,) rad/s)``."""
        ...


@dataclass(frozen=True)
class Command:
    """What a plant executes for one control period, per rover of ``rows``.

    Holonomic plants (F0) move by ``velocity_m_s``; differential-drive plants (F1–F3) take the
    twist ``(linear_m_s, angular_rad_s)`` and hold it, as Gazebo's DiffDrive does.
    """

    velocity_m_s: FloatArray | None
    """``(n, 2)``: the safe velocity ``w*`` (None when only a twist is known, e.g. from ROS)."""
    linear_m_s: FloatArray | None
    """``(n,)`` forward speed (None for a holonomic command)."""
    angular_rad_s: FloatArray | None
    """``(n,)`` yaw rate."""


class Plant(Protocol):
    """A batch of rovers moved one control period at a time: one back end of the closed loop.

    ``reset`` starts episodes in some rows; then every cycle the loop reads ``pose``, sends a
    :class:`Command` with ``apply`` and calls ``advance``. Rows not named in a call keep still.
    """

    def reset(self, rows: Rows, scenarios: ScenarioBatch, yaw_rad: FloatArray) -> None:
        """Start the episodes of ``scenarios`` (one per row) facing ``yaw_rad (n,)``."""
        ...

    def pose(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        """``(position (n, 2), yaw (n,))`` of the reference point, as the pose publisher reports it."""
        ...

    def apply(self, rows: Rows, command: Command) -> None:
        """Send the command; it is held until the next one."""
        ...

    def advance(self, rows: Rows) -> None:
        """Run one control period."""
        ...

    def trace(self, rows: Rows) -> list[FloatArray] | None:
        """The reference point's path during the last period, ``(m_i, 2)`` per row including both
        samples, where it is not the straight chord between them (physics); else None."""
        ...

    def extras(self, rows: Rows) -> dict[str, list[object]]:
        """Fidelity-specific results of the episodes in ``rows`` so far, one entry per row
        (e.g. ``contacts``: the rover–boulder touches)."""
        ...

    def close(self) -> None:
        """Release what the plant holds (renderers, native handles)."""
        ...
