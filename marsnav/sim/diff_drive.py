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
from dataclasses import dataclass

from marsnav.sdf.reader import Plugin, SdfError


@dataclass(frozen=True)
class SpeedLimits:
    """One speed limiter's bounds (units of the quantity per s⁰, s¹, s²); ±inf means none."""

    min_velocity: float = -math.inf
    max_velocity: float = math.inf
    min_acceleration: float = -math.inf
    max_acceleration: float = math.inf
    min_jerk: float = -math.inf
    max_jerk: float = math.inf

    def limit(self, value: float, previous: float, before_previous: float, dt_s: float) -> float:
        """The limited command given the two previous limited commands (``gz::math::SpeedLimiter``)."""
        if math.isfinite(self.min_jerk) or math.isfinite(self.max_jerk):
            dv, dv0 = value - previous, previous - before_previous
            dt2 = 2.0 * dt_s * dt_s
            da = min(max(dv - dv0, self.min_jerk * dt2), self.max_jerk * dt2)
            value = previous + dv0 + da
        if math.isfinite(self.min_acceleration) or math.isfinite(self.max_acceleration):
            dv = min(max(value - previous, self.min_acceleration * dt_s), self.max_acceleration * dt_s)
            value = previous + dv
        return min(max(value, self.min_velocity), self.max_velocity)


def _limits(plugin: Plugin, kind: str) -> SpeedLimits:
    values = {}
    for quantity in ("velocity", "acceleration", "jerk"):
        for bound in ("min", "max"):
            default = -math.inf if bound == "min" else math.inf
            value = plugin.number(f"{bound}_{quantity}", default)
            value = plugin.number(f"{bound}_{kind}_{quantity}", value)
            values[f"{bound}_{quantity}"] = value
        if values[f"min_{quantity}"] > values[f"max_{quantity}"]:
            raise SdfError(f"{plugin.where}: min_{kind}_{quantity} {values[f'min_{quantity}']} exceeds "
                           f"max_{kind}_{quantity} {values[f'max_{quantity}']}")
    return SpeedLimits(**values)


@dataclass(frozen=True)
class DiffDriveParams:
    """The DiffDrive plugin's parameters (metres, seconds, radians)."""

    left_joints: tuple[str, ...]
    right_joints: tuple[str, ...]
    wheel_separation_m: float
    wheel_radius_m: float
    linear: SpeedLimits
    angular: SpeedLimits
    topic: str
    odom_publish_frequency_hz: float

    @staticmethod
    def from_plugin(plugin: Plugin) -> DiffDriveParams:
        left, right = plugin.texts("left_joint"), plugin.texts("right_joint")
        if not left or not right:
            raise SdfError(f"{plugin.where}: DiffDrive needs <left_joint> and <right_joint>")
        separation = plugin.number("wheel_separation", 1.0)
        radius = plugin.number("wheel_radius", 0.2)
        for name, value in (("wheel_separation", separation), ("wheel_radius", radius)):
            if value <= 0:
                raise SdfError(f"{plugin.where}/<{name}>: must be > 0, got {value}")
        return DiffDriveParams(left, right, separation, radius, _limits(plugin, "linear"),
                               _limits(plugin, "angular"), plugin.text("topic", "cmd_vel"),
                               plugin.number("odom_publish_frequency", 50.0))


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
