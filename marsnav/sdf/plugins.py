"""The parameters of the rover's Gazebo system plugins, read from the world file.

* DiffDrive (gz-sim ``DiffDrive.cc`` and ``gz::math::SpeedLimiter``): the wheel joints, the
  wheel separation and radius, and the linear and angular speed limiters'
  ``min/max_{linear,angular}_{velocity,acceleration,jerk}`` (the older
  ``min/max_{velocity,acceleration,jerk}`` applying to both);
* PosePublisher: the update period and whether the model's own pose is published.

Read once here, used by the physics emulation (:mod:`marsnav.sim`), the DART engine and the
check of a world against the configuration (:mod:`marsnav.sdf.check`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marsnav.sdf.schema import Model, Plugin, SdfError, World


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
            dt2 = dt_s * dt_s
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


@dataclass(frozen=True)
class PosePublisherParams:
    update_period_ns: int
    """0 means every step (no ``update_frequency``)."""
    publishes_model_pose: bool
    topic: str

    @staticmethod
    def from_plugin(plugin: Plugin, model_name: str) -> PosePublisherParams:
        frequency = plugin.number("update_frequency", -1.0)
        if frequency == 0:
            raise SdfError(f"{plugin.where}/<update_frequency>: must not be 0")
        period = round(1e9 / frequency) if frequency > 0 else 0
        nested = plugin.flag("publish_nested_model_pose", False)
        model = plugin.flag("publish_model_pose", nested)
        return PosePublisherParams(period, nested and model, f"/model/{model_name}/pose")


def driven_model(world: World) -> Model:
    """The world's rover: its one model with a DiffDrive plugin (else :class:`SdfError`)."""
    driven = [m for m in world.models.values() if m.plugin("DiffDrive") is not None]
    if len(driven) != 1:
        raise SdfError(f"{world.source}: expected exactly one model with a DiffDrive plugin, found "
                       f"{len(driven)} ({', '.join(m.name for m in driven) or 'none'})")
    return driven[0]
