"""Every number computed from the system configuration, in one place.

:func:`derive` turns the sections of a :class:`~marsnav.system.config.SystemConfig` into a
:class:`Derived`:
the filter's guarded radius and margins, the controller's limits in radians, the F1 cycle limit
and DiffDrive's limits for the SDF world. It also refuses combinations that cannot be run safely
(guarded disks that close every gap between boulders, a filter weaker than the env's rule, a wall
margin that puts legal starts outside the safe set), naming the key to change.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from marsnav.env.config import ConfigError, EnvConfig
from marsnav.safety.deployment import DeploymentMargin
from marsnav.system.sections import FilterConfig, RoverConfig


@dataclass(frozen=True)
class DiffDriveLimits:
    """DiffDrive's limiter bounds written into the SDF world (symmetric: ``min = −max``)."""

    linear_velocity_m_s: float
    angular_velocity_rad_s: float
    linear_acceleration_m_s2: float
    angular_acceleration_rad_s2: float


@dataclass(frozen=True)
class Derived:
    """What the settings imply (metres, seconds, radians)."""

    guarded_radius_m: float | None
    """Radius around a boulder centre the filter keeps the reference point out of (None: no filter)."""
    filter_clearance_m: float | None
    """``guarded_radius_m − env.boulder_radius_m``: the filter's ``clearance_m``."""
    wall_margin_m: float
    """Distance the filter keeps the reference point from each map edge."""
    margin: DeploymentMargin | None
    """The deployment margin's terms (``filter.mode == "deployment"`` only)."""
    max_turn_rate_rad_s: float
    align_tolerance_rad: float
    turn_per_cycle_rad: float
    """``ω_max·Δt``: the most one control cycle can turn."""
    f1_max_cycles: int
    """Time limit of the deployed fidelities (F1–F3), in control cycles."""
    diff_drive: DiffDriveLimits
    pose_rate_hz: float
    """PosePublisher's rate: one pose per control period."""
    pocket_near_m: float | None
    """How close to a guarded circle the pocket rule acts: one full step ``v·Δt`` (None: no
    filter, or ``filter.pocket_escape`` off)."""

    def max_cycles(self, fidelity: str, max_steps: int) -> int:
        """The time limit of a fidelity: the env's ``max_steps`` at F0, F1's limit beyond."""
        return max_steps if fidelity == "F0" else self.f1_max_cycles

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        if self.margin is not None:
            data["margin"] = self.margin.to_dict()
        return data


def f1_max_cycles(max_steps: int, step_m: float, slide_radius_m: float, turn_per_cycle_rad: float) -> int:
    """F1's time limit in cycles: F0's driving budget plus the most turning it can need.

    F1 must give the rover the same driving budget as F0 (``max_steps`` steps of ``v·Δt``) plus
    the time turning costs, or F1 would report turning as timeouts instead of as time. The worst
    case per episode: the first turn, up to 180° from the spawn heading, ``ceil(π / ωΔt)``
    cycles; then per drive cycle at most the turning of the sharpest steady curve the filter asks
    for, sliding along a guarded circle of radius ``slide_radius_m`` at ``v·Δt`` per step: a
    heading change of ``v·Δt / R`` per step, ``ceil(v·Δt / (R·ωΔt))`` cycles. With the
    assignment's numbers: ``200·(1 + 2) + 18 = 618``.
    """
    per_drive = math.ceil(step_m / slide_radius_m / turn_per_cycle_rad)
    initial = math.ceil(math.pi / turn_per_cycle_rad)
    return max_steps * (1 + per_drive) + initial


def derive(env: EnvConfig, rover: RoverConfig, filt: FilterConfig) -> Derived:
    """The :class:`Derived` numbers of a configuration's sections; raises :class:`ConfigError`
    naming the key to change when the combination cannot be run safely."""
    step_m = env.speed_m_s * env.dt_s
    heading_error = 0.0 if rover.execution == "certified" else rover.align_tolerance_rad
    margin = None
    if filt.mode == "none":
        radius, wall = None, 0.0
    elif filt.mode == "assignment":
        radius, wall = env.guarded_radius_m, 0.0
    else:
        margin = DeploymentMargin(physical_radius_m=env.boulder_radius_m + filt.footprint_m,
                                  heading_error_rad=heading_error, pose_error_m=filt.pose_error_m,
                                  step_m=step_m)
        radius, wall = margin.guarded_radius_m, margin.wall_margin_m
    if radius is not None:
        _check_filter(env, filt, radius, wall)
    turn = rover.max_turn_rate_rad_s * env.dt_s
    return Derived(
        guarded_radius_m=radius,
        filter_clearance_m=None if radius is None else radius - env.boulder_radius_m,
        wall_margin_m=wall, margin=margin,
        max_turn_rate_rad_s=rover.max_turn_rate_rad_s, align_tolerance_rad=rover.align_tolerance_rad,
        turn_per_cycle_rad=turn,
        f1_max_cycles=f1_max_cycles(env.max_steps, step_m, env.guarded_radius_m, turn)
        if env.guarded_radius_m > 0 else env.max_steps + math.ceil(math.pi / turn),
        diff_drive=DiffDriveLimits(env.speed_m_s, rover.max_turn_rate_rad_s,
                                   rover.max_linear_acceleration_m_s2,
                                   rover.max_angular_acceleration_rad_s2),
        pose_rate_hz=1.0 / env.dt_s,
        pocket_near_m=step_m if radius is not None and filt.pocket_escape else None,
    )


def _check_filter(env: EnvConfig, filt: FilterConfig, radius: float, wall: float) -> None:
    culprit = "filter.pose_error_m" if filt.mode == "deployment" else "env.clearance_m"
    if radius < env.guarded_radius_m:
        raise ConfigError("filter.footprint_m",
                          f"gives a guarded radius of {radius:.3f} m, less than the env's rule "
                          f"env.boulder_radius_m + env.clearance_m = {env.guarded_radius_m:.3f} m: the "
                          "filter would let the rover break the clearance rule; raise filter.footprint_m")
    if env.num_boulders >= 2 and 2 * radius >= env.min_boulder_separation_m:
        raise ConfigError(culprit,
                          f"makes the guarded radius {radius:.3f} m: two boulders "
                          f"env.min_boulder_separation_m = {env.min_boulder_separation_m} m apart "
                          "would leave no gap to drive through; lower it, env.boulder_radius_m or "
                          "filter.footprint_m")
    if wall >= env.placement_margin_m:
        raise ConfigError("filter.pose_error_m",
                          f"makes the wall margin {wall:.3f} m, at least env.placement_margin_m = "
                          f"{env.placement_margin_m} m: a legal start would lie outside the safe set")
