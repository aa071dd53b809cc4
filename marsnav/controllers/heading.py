"""The heading controller: a safe velocity becomes differential-drive commands.

Each 1 Hz cycle the rover either turns in place towards the commanded direction or, once its
heading is within the alignment tolerance, drives straight ahead. Two rules decide the speed:

* **assignment** (the assignment's §6): drive at the commanded speed ``‖w*‖``;
* **certified**: drive at the largest speed ``s*`` for which every CBF row holds for the motion
  the rover really executes, ``s*·(cos ψ, sin ψ)`` (the filter computes it:
  ``VelocityFilter.certified_speed``), provided ``s*`` is at least ``min_speed_fraction·‖w*‖``;
  otherwise turn. The guarantee then covers the executed motion, not only the commanded one, so a
  wide tolerance (10–20°) is safe and saves most turning cycles.

The rule is written once, as the pure function :func:`heading_command`, which broadcasts over a
leading batch axis; :class:`HeadingController` holds the limits (built from the system
configuration by :func:`marsnav.compose.build_controller`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.rules import in_target

FloatArray = NDArray[np.float64]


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
    max_turn_rate_rad_s: float,
    align_tolerance_rad: float,
    max_speed_m_s: float,
    dt_s: float,
    certified_speed_m_s: ArrayLike | None = None,
    min_speed_fraction: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Turn-then-drive command for one cycle (the assignment's §6, steps 3–4).

    With ``e`` = :func:`heading_error_rad` and ``aligned = |e| < align_tolerance_rad``:

    * assignment rule (``certified_speed_m_s`` None): if aligned, drive at
      ``min(‖velocity‖, max_speed_m_s)`` with no rotation;
    * certified rule: if aligned and ``s* ≥ min_speed_fraction·‖velocity‖`` and ``s* > 0``,
      drive at ``min(s*, max_speed_m_s)`` with no rotation;

    otherwise rotate in place with ``ω = sign(e)·min(|e|/dt_s, max_turn_rate_rad_s)`` and no
    translation. A zero velocity gives ``(0, 0)``.

    Args:
        yaw_rad: heading, shape ``()`` or ``(N,)``, radians.
        velocity_m_s: commanded (safe) velocity in the world frame, shape ``(2,)`` or ``(N, 2)``.
        certified_speed_m_s: the certified speed along the heading, shape of ``yaw_rad`` (m/s).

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
    if certified_speed_m_s is None:
        drive = moving & aligned
        linear = np.where(drive, np.minimum(speed, max_speed_m_s), 0.0)
    else:
        certified = _finite(certified_speed_m_s, "certified_speed_m_s", "m/s")
        drive = moving & aligned & (certified > 0.0) & (certified >= min_speed_fraction * speed)
        linear = np.where(drive, np.minimum(certified, max_speed_m_s), 0.0)
    # min(|e|/Δt, ω_max) turns exactly onto the direction when the error fits in one cycle
    # (a deadbeat step), and at the rate limit otherwise.
    rate = np.minimum(np.abs(error) / dt_s, max_turn_rate_rad_s)
    angular = np.where(moving & ~drive, np.sign(error) * rate, 0.0)
    return linear, angular


def stop_in_target(linear_m_s: ArrayLike, angular_rad_s: ArrayLike, position_m: ArrayLike,
                   target_m: ArrayLike, target_half_size_m: float,
                   ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """The assignment's §6 step 5: a zero command where the reference point is in the target.

    The target square is the env's (:func:`marsnav.env.rules.in_target`, closed). Returns the
    commands and where the rover is in the target: the one judgement of arrival, which the
    decision carries (:attr:`marsnav.loop.stack.Decision.arrived`) so no caller judges it again.
    Shapes: commands ``()`` / ``(N,)``, positions ``(2,)`` / ``(N, 2)``, metres.
    """
    inside = in_target(_finite(position_m, "position_m", "m"), _finite(target_m, "target_m", "m"),
                       target_half_size_m)
    return (np.where(inside, 0.0, np.asarray(linear_m_s, dtype=np.float64)),
            np.where(inside, 0.0, np.asarray(angular_rad_s, dtype=np.float64)), np.asarray(inside))


@dataclass(frozen=True)
class HeadingController:
    """Turn in place until aligned, then drive; the assignment's or the certified speed rule.

    Commands never exceed ``max_speed_m_s`` or ``max_turn_rate_rad_s`` in magnitude.
    """

    max_turn_rate_rad_s: float
    """Largest angular velocity commanded (rad/s)."""
    align_tolerance_rad: float
    """The rover drives only when ``|heading error| <`` this (rad)."""
    max_speed_m_s: float
    """Largest linear velocity commanded (m/s)."""
    dt_s: float
    """Control period: a command is held for this long (s)."""
    certified: bool = False
    """True: the certified speed rule (see the module docstring); False: the assignment's."""
    min_speed_fraction: float = 0.0
    """Certified rule only: drive only if ``s* ≥`` this ``·‖w*‖``."""

    def __post_init__(self) -> None:
        for name in ("max_turn_rate_rad_s", "align_tolerance_rad", "max_speed_m_s", "dt_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0):
                raise ValueError(f"HeadingController.{name} must be a finite number > 0, got {value!r}")
        if self.align_tolerance_rad >= math.pi:
            raise ValueError(f"HeadingController.align_tolerance_rad must be below π, got "
                             f"{self.align_tolerance_rad!r}; it is in radians (use math.radians(1))")
        if not 0.0 <= self.min_speed_fraction <= 1.0:
            raise ValueError(f"HeadingController.min_speed_fraction must lie in [0, 1], got "
                             f"{self.min_speed_fraction!r}")

    def command(self, yaw_rad: float, velocity_m_s: ArrayLike,
                certified_speed_m_s: float | None = None) -> tuple[float, float]:
        """``(linear_m_s, angular_rad_s)`` for one rover: yaw scalar, velocity shape ``(2,)``."""
        velocity = np.asarray(velocity_m_s, dtype=np.float64)
        if np.ndim(yaw_rad) != 0 or velocity.shape != (2,):
            raise ValueError(f"command expects a scalar yaw and a (2,) velocity, got shapes "
                             f"{np.shape(yaw_rad)} and {velocity.shape}; use command_batch for batches")
        certified = None if certified_speed_m_s is None else np.asarray(certified_speed_m_s)
        linear, angular = self.command_batch(np.asarray(yaw_rad), velocity, certified)
        return float(linear), float(angular)

    def command_batch(self, yaw_rad: ArrayLike, velocity_m_s: ArrayLike,
                      certified_speed_m_s: ArrayLike | None = None) -> tuple[FloatArray, FloatArray]:
        """Arrays ``(linear_m_s, angular_rad_s)`` of shape ``(N,)`` for yaw ``(N,)``, velocity
        ``(N, 2)`` and, under the certified rule, the certified speed ``(N,)``."""
        if self.certified and certified_speed_m_s is None:
            raise ValueError("the certified rule needs the certified speed along the heading "
                             "(VelocityFilter.certified_speed); the stack passes it")
        return heading_command(yaw_rad, velocity_m_s, max_turn_rate_rad_s=self.max_turn_rate_rad_s,
                               align_tolerance_rad=self.align_tolerance_rad,
                               max_speed_m_s=self.max_speed_m_s, dt_s=self.dt_s,
                               certified_speed_m_s=certified_speed_m_s if self.certified else None,
                               min_speed_fraction=self.min_speed_fraction)

    def cycles_to_align(self, angle_rad: ArrayLike) -> NDArray[np.int64]:
        """:func:`cycles_to_align` with this controller's limits."""
        return cycles_to_align(angle_rad, self.max_turn_rate_rad_s, self.align_tolerance_rad, self.dt_s)


def cycles_to_align(angle_rad: ArrayLike, max_turn_rate_rad_s: float, align_tolerance_rad: float,
                    dt_s: float) -> NDArray[np.int64]:
    """Turning cycles before the rover drives, for a fixed direction at ``angle_rad`` off its heading.

    Each cycle removes ``ω_max·Δt`` of error while more than that remains, and the rest exactly
    once it fits in one cycle; the rover stops turning as soon as ``|e| <`` tolerance. So for
    ``|θ| ≥`` tolerance the count is the smallest ``k`` with ``|θ| − k·ω_maxΔt <`` tol, capped by
    ``ceil(|θ|/ω_maxΔt)``: it equals ``ceil(|θ|/ω_maxΔt)`` unless ``|θ|`` exceeds a multiple of
    ``ω_maxΔt`` by less than the tolerance (then the leftover is already aligned and it is one
    fewer). ``|θ| <`` tolerance needs no turn. Exact arithmetic; floating-point F1 agrees away
    from those edges by more than rounding.
    """
    theta = np.abs(np.asarray(angle_rad, dtype=np.float64))
    step = max_turn_rate_rad_s * dt_s
    full = np.ceil(theta / step)
    early = np.floor((theta - align_tolerance_rad) / step) + 1
    return np.where(theta < align_tolerance_rad, 0, np.minimum(full, early)).astype(np.int64)
