"""Observation layouts: what a policy sees, by name.

The assignment's observation is ``[x, y, xT, yT, d, dx, dy]``: rover position, target position,
distance from the rover to the nearest boulder's *edge* and the unit vector to that boulder's
centre. A policy trained for the deployed rover may also see its heading ``ψ``, as the documented
extension ``[x, y, xT, yT, d, dx, dy, cos ψ, sin ψ]`` (a unicycle's best direction depends on
where it points: turning in place costs whole control cycles). A policy names its layout in
``observation_names``; every fidelity and the ROS node build it with :func:`build_observation`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.rules import observation

ASSIGNMENT_OBSERVATION: tuple[str, ...] = ("x", "y", "xT", "yT", "d", "dx", "dy")
"""The assignment's observation (7 values)."""
HEADING_OBSERVATION: tuple[str, ...] = ASSIGNMENT_OBSERVATION + ("cos_yaw", "sin_yaw")
"""The assignment's observation and the rover's heading (9 values)."""
LAYOUTS: dict[str, tuple[str, ...]] = {"assignment": ASSIGNMENT_OBSERVATION, "heading": HEADING_OBSERVATION}


def reads_heading(names: tuple[str, ...] | list[str]) -> bool:
    """Whether a policy of observation layout ``names`` reads the rover's heading (so it runs on
    a plant that has one, F1–F3, not the holonomic F0)."""
    return tuple(names) == HEADING_OBSERVATION


def layout_name(names: tuple[str, ...] | list[str]) -> str:
    """``assignment`` or ``heading`` for a list of observation names; ``ValueError`` otherwise."""
    for name, layout in LAYOUTS.items():
        if tuple(names) == layout:
            return name
    raise ValueError(f"unknown observation layout {list(names)}; known layouts: "
                     + "; ".join(f"{k} = {list(v)}" for k, v in LAYOUTS.items()))


def build_observation(names: tuple[str, ...], position: ArrayLike, yaw_rad: ArrayLike, target: ArrayLike,
                      distance: ArrayLike, direction: ArrayLike) -> NDArray[np.float32]:
    """The observation of layout ``names`` (float32, ``(N, len(names))`` or ``(len(names),)``) from
    the rover position, heading, target and a :func:`marsnav.env.nearest_obstacle` result."""
    base = observation(position, target, distance, direction)
    if names == ASSIGNMENT_OBSERVATION:
        return base
    if names == HEADING_OBSERVATION:
        yaw = np.asarray(yaw_rad, dtype=np.float64)
        heading = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1).astype(np.float32)
        return np.concatenate([base, heading], axis=-1)
    layout_name(names)  # raises, naming the layouts
    raise AssertionError("unreachable")
