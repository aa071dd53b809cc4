"""Gazebo's DiffDrive system, emulated: a held twist command becomes two wheel speeds.

What it reproduces (gz-sim ``DiffDrive.cc`` and ``gz::math::SpeedLimiter``):

* the command ``(linear.x, angular.z)`` is held until a new one arrives — there is no command
  timeout, so a controller that goes silent leaves the rover driving;
* every physics step the held command passes the linear and angular speed limiters (jerk, then
  acceleration, then velocity, each against the previous limited outputs), and the limited twist
  becomes the wheel speeds ``(v ∓ ω·s/2)/r`` (left, right) in rad/s, applied on the next step;
* the limits come from the plugin's parameters: ``min/max_{linear,angular}_{velocity,
  acceleration,jerk}``, with the older ``min/max_{velocity,acceleration,jerk}`` applying to both.
"""

from __future__ import annotations

import math

from marsnav.sdf.plugins import DiffDriveParams


class DiffDrive:
    """The held command, the limiter state and the resulting wheel speeds (rad/s)."""

    def __init__(self, params: DiffDriveParams) -> None:
        self.params = params
        self.target = (0.0, 0.0)
        """The last command received: ``(linear m/s, angular rad/s)``."""
        self._last0 = (0.0, 0.0)
        self._last1 = (0.0, 0.0)
        self.left_speed_rad_s = 0.0
        self.right_speed_rad_s = 0.0
        self.steady = True
        """True when another :meth:`update` cannot change anything until a new command arrives
        (the limiters reached their fixed point), so the physics may run several steps at once."""

    def command(self, linear_m_s: float, angular_rad_s: float) -> None:
        """A new twist (``linear.x``, ``angular.z``); it is held until the next one."""
        linear, angular = float(linear_m_s), float(angular_rad_s)
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError(f"DiffDrive command must be finite, got linear={linear_m_s!r}, "
                             f"angular={angular_rad_s!r}; the previous command stays in force")
        self.target = (linear, angular)
        self.steady = False

    @property
    def limited(self) -> tuple[float, float]:
        """The twist the wheels are executing after the limiters: ``(m/s, rad/s)``."""
        return self._last0

    def update(self, dt_s: float) -> None:
        """One physics step's ``PostUpdate``: limit the held command, set the wheel speeds."""
        p = self.params
        linear = p.linear.limit(self.target[0], self._last0[0], self._last1[0], dt_s)
        angular = p.angular.limit(self.target[1], self._last0[1], self._last1[1], dt_s)
        self.steady = (linear, angular) == self._last0 == self._last1
        self._last1, self._last0 = self._last0, (linear, angular)
        half = angular * p.wheel_separation_m / 2.0
        self.right_speed_rad_s = (linear + half) / p.wheel_radius_m
        self.left_speed_rad_s = (linear - half) / p.wheel_radius_m
