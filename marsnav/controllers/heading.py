"""The heading controller: a safe velocity becomes differential-drive commands (DESIGN.md §4).

Each 1 Hz cycle the rover either turns in place towards the commanded direction or, once its
heading is within the alignment tolerance, drives straight ahead at the commanded speed. The rule
is written once, as the pure function :func:`heading_command`, which broadcasts over a leading
batch axis; :class:`HeadingController` holds the limits and offers a single and a batched form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

MAX_TURN_RATE_RAD_S = math.radians(10.0)
"""The assignment's angular velocity limit (10°/s)."""
ALIGN_TOLERANCE_RAD = math.radians(1.0)
"""The assignment's alignment threshold (1°): below it the rover drives."""
MAX_SPEED_M_S = 0.5
"""The assignment's linear velocity limit (0.5 m/s)."""


def _finite(value: ArrayLike, name: str, unit: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite ({unit}), got {value!r}; a non-finite pose or "
                         "velocity must never reach the wheels: stop the rover and check its source")
    return array


def heading_error_rad(yaw_rad: ArrayLike, velocity_m_s: ArrayLike) -> FloatArray:
    """Signed angle in ``[-π, π]`` from the heading ``yaw_rad`` to the direction of ``velocity_m_s``.

    Computed as the bearing of the velocity expressed in the rover frame, so it is already
    wrapped and exact to rounding near zero (no ``yaw ± 2π`` arithmetic). Shapes ``()`` with
    ``(2,)`` or ``(N,)`` with ``(N, 2)``; 0 for a zero velocity.
    """
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    velocity = np.asarray(velocity_m_s, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    forward = c * velocity[..., 0] + s * velocity[..., 1]
    left = c * velocity[..., 1] - s * velocity[..., 0]
    return np.arctan2(left, forward)


def heading_command(
    yaw_rad: ArrayLike,
    velocity_m_s: ArrayLike,
    *,
    max_turn_rate_rad_s: float = MAX_TURN_RATE_RAD_S,
    align_tolerance_rad: float = ALIGN_TOLERANCE_RAD,
    max_speed_m_s: float = MAX_SPEED_M_S,
    dt_s: float = 1.0,
) -> tuple[FloatArray, FloatArray]:
    """Turn-then-drive command for one cycle (the assignment's §6, steps 3–4).

    With ``e`` = :func:`heading_error_rad`: if ``|e| < align_tolerance_rad`` drive at
    ``min(‖velocity‖, max_speed_m_s)`` with no rotation; otherwise rotate in place with
    ``ω = sign(e)·min(|e|/dt_s, max_turn_rate_rad_s)`` and no translation. A zero velocity
    gives ``(0, 0)``.

    Args:
        yaw_rad: heading, shape ``()`` or ``(N,)``, radians.
        velocity_m_s: commanded (safe) velocity in the world frame, shape ``(2,)`` or ``(N, 2)``.

    Returns:
        ``(linear_m_s, angular_rad_s)``, each of ``yaw_rad``'s shape.

    Raises:
        ValueError: a non-finite input (named), or shapes that do not match.
    """
    yaw = _finite(yaw_rad, "yaw_rad", "rad")
    velocity = _finite(velocity_m_s, "velocity_m_s", "m/s")
    if velocity.shape[-1:] != (2,) or velocity.shape[:-1] != yaw.shape:
        raise ValueError("heading_command expects yaw () with velocity (2,), or yaw (N,) with "
                         f"velocity (N, 2); got {yaw.shape} and {velocity.shape}")
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    error = heading_error_rad(yaw, velocity)
    moving = speed > 0.0
    aligned = np.abs(error) < align_tolerance_rad
    linear = np.where(moving & aligned, np.minimum(speed, max_speed_m_s), 0.0)
    # min(|e|/Δt, ω_max) turns exactly onto the direction when the error fits in one cycle
    # (a deadbeat step), and at the rate limit otherwise.
    rate = np.minimum(np.abs(error) / dt_s, max_turn_rate_rad_s)
    angular = np.where(moving & ~aligned, np.sign(error) * rate, 0.0)
    return linear, angular


def stop_in_target(linear_m_s: ArrayLike, angular_rad_s: ArrayLike, position_m: ArrayLike,
                   target_m: ArrayLike, target_half_size_m: float = 1.0) -> tuple[FloatArray, FloatArray]:
    """The assignment's §6 step 5: a zero command where the reference point is in the target.

    The target square is closed (``max(|x − xT|, |y − yT|) ≤ half size``), as in the env's rule.
    Shapes: commands ``()`` / ``(N,)``, positions ``(2,)`` / ``(N, 2)``, metres.
    """
    delta = np.abs(_finite(position_m, "position_m", "m") - _finite(target_m, "target_m", "m"))
    inside = np.max(delta, axis=-1) <= target_half_size_m
    return (np.where(inside, 0.0, np.asarray(linear_m_s, dtype=np.float64)),
            np.where(inside, 0.0, np.asarray(angular_rad_s, dtype=np.float64)))


@dataclass(frozen=True)
class HeadingController:
    """Turn in place until aligned, then drive (DESIGN.md §4), with the assignment's limits.

    Commands never exceed ``max_speed_m_s`` or ``max_turn_rate_rad_s`` in magnitude.
    """

    max_turn_rate_rad_s: float = MAX_TURN_RATE_RAD_S
    """Largest angular velocity commanded (rad/s)."""
    align_tolerance_rad: float = ALIGN_TOLERANCE_RAD
    """The rover drives only when ``|heading error| <`` this (rad)."""
    max_speed_m_s: float = MAX_SPEED_M_S
    """Largest linear velocity commanded (m/s)."""
    dt_s: float = 1.0
    """Control period: a command is held for this long (s)."""

    def __post_init__(self) -> None:
        for name in ("max_turn_rate_rad_s", "align_tolerance_rad", "max_speed_m_s", "dt_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0):
                raise ValueError(f"HeadingController.{name} must be a finite number > 0, got {value!r}")
        if self.align_tolerance_rad >= math.pi:
            raise ValueError(f"HeadingController.align_tolerance_rad must be below π, got "
                             f"{self.align_tolerance_rad!r}; it is in radians (use math.radians(1))")

    def command(self, yaw_rad: float, velocity_m_s: ArrayLike) -> tuple[float, float]:
        """``(linear_m_s, angular_rad_s)`` for one rover: yaw scalar, velocity shape ``(2,)``."""
        velocity = np.asarray(velocity_m_s, dtype=np.float64)
        if np.ndim(yaw_rad) != 0 or velocity.shape != (2,):
            raise ValueError(f"command expects a scalar yaw and a (2,) velocity, got shapes "
                             f"{np.shape(yaw_rad)} and {velocity.shape}; use command_batch for batches")
        linear, angular = self.command_batch(np.asarray(yaw_rad), velocity)
        return float(linear), float(angular)

    def command_batch(self, yaw_rad: ArrayLike, velocity_m_s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Arrays ``(linear_m_s, angular_rad_s)`` of shape ``(N,)`` for yaw ``(N,)``, velocity ``(N, 2)``."""
        return heading_command(yaw_rad, velocity_m_s, max_turn_rate_rad_s=self.max_turn_rate_rad_s,
                               align_tolerance_rad=self.align_tolerance_rad,
                               max_speed_m_s=self.max_speed_m_s, dt_s=self.dt_s)


def cycles_to_align(angle_rad: ArrayLike, max_turn_rate_rad_s: float = MAX_TURN_RATE_RAD_S,
                    align_tolerance_rad: float = ALIGN_TOLERANCE_RAD, dt_s: float = 1.0) -> NDArray[np.int64]:
    """Turning cycles before the rover drives, for a fixed direction at ``angle_rad`` off its heading.

    Each cycle removes ``ω_max·Δt`` (10°) of error while more than that remains, and the rest
    exactly once it fits in one cycle; the rover stops turning as soon as ``|e| <`` tolerance.
    So for ``|θ| ≥`` tolerance the count is the smallest ``k`` with ``|θ| − k·ω_maxΔt <`` tol,
    capped by ``ceil(|θ|/ω_maxΔt)``: it equals ``ceil(|θ|/10°)`` unless ``|θ|`` exceeds a
    multiple of 10° by less than the tolerance (then the leftover is already aligned and it is
    one fewer). ``|θ| <`` tolerance needs no turn. Exact arithmetic; floating-point F1 agrees
    away from those edges by more than rounding.
    """
    theta = np.abs(np.asarray(angle_rad, dtype=np.float64))
    step = max_turn_rate_rad_s * dt_s
    full = np.ceil(theta / step)
    early = np.floor((theta - align_tolerance_rad) / step) + 1
    return np.where(theta < align_tolerance_rad, 0, np.minimum(full, early)).astype(np.int64)
