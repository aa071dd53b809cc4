"""Every number computed from the system configuration, in one place.

:func:`derive` turns the sections of a :class:`~marsnav.system.config.SystemConfig` into a
:class:`Derived`:
the filter's guarded radius and margins, the controller's limits in radians, the F1 cycle limit
and DiffDrive's limits for the SDF world. It also refuses combinations that cannot be run safely
(guarded disks that close every gap between boulders, a filter weaker than the env's rule, a wall
margin that puts legal starts outside the safe set), naming the key to change.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from typing import Any

from marsnav.env.config import ConfigError, EnvConfig, quote
from marsnav.env.scenario import packing_problem, target_problem
from marsnav.safety.deployment import DeploymentMargin
from marsnav.system.sections import FilterConfig, RoverConfig

MAX_EPISODE_CYCLES = 1_000_000
"""The longest time limit a configuration may imply, in control cycles (F1's limit
:func:`f1_max_cycles`; 11.6 days at 1 Hz). A turn rate, a time step or a guarded radius near 0
makes that limit explode (a denormal turn rate divides to ``inf``); the closed loop keeps each live
rover's path (16 B a cycle, 16 MB per rover at this bound), so a longer limit is work no
campaign can finish, refused here rather than found out by a run."""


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
    arrival_half_size_m: float
    """Half side of the square the decision stops the rover in: the target square shrunk by the
    pose-error budget, ``env.target_half_size_m − filter.pose_error_m``. A measured pose inside
    it puts the true pose inside the target square for every error within the budget, so the
    rover never stops for good just outside the target (:func:`arrival_half_size_m`)."""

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


def arrival_half_size_m(target_half_size_m: float, pose_error_m: float) -> float:
    """Half side of the square in which a measured pose proves arrival: ``|x̂ − x| ≤ δ`` and
    ``|x̂ − c|∞ ≤ h − δ`` give ``|x − c|∞ ≤ h`` (each coordinate of the error is at most its
    norm; machine-checked in ``tests/test_safety_proofs.py``)."""
    return target_half_size_m - pose_error_m


def derive(env: EnvConfig, rover: RoverConfig, filt: FilterConfig) -> Derived:
    """The :class:`Derived` numbers of a configuration's sections; raises :class:`ConfigError`
    naming the key to change when the combination cannot be run safely, would imply an episode
    longer than :data:`MAX_EPISODE_CYCLES`, or leaves the placement rules no room
    (:func:`check_placement`)."""
    sections = {"env": env, "rover": rover, "filter": filt}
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
        _check_filter(sections, radius, wall)
    turn = rover.max_turn_rate_rad_s * env.dt_s
    cycles = _episode_cycles(sections, step_m, turn)
    check_placement(env)
    arrival = arrival_half_size_m(env.target_half_size_m, filt.pose_error_m)
    if not arrival > 0.0:
        key = _culprit(sections, ("filter.pose_error_m", "env.target_half_size_m"))
        raise ConfigError(key, f"leaves no square in which a measured pose proves arrival: "
                          f"filter.pose_error_m = {filt.pose_error_m:g} m is not below "
                          f"env.target_half_size_m = {env.target_half_size_m:g} m; the rover could "
                          "never know it is in the target")
    return Derived(
        guarded_radius_m=radius,
        filter_clearance_m=None if radius is None else radius - env.boulder_radius_m,
        wall_margin_m=wall, margin=margin,
        max_turn_rate_rad_s=rover.max_turn_rate_rad_s, align_tolerance_rad=rover.align_tolerance_rad,
        turn_per_cycle_rad=turn,
        f1_max_cycles=cycles,
        diff_drive=DiffDriveLimits(env.speed_m_s, rover.max_turn_rate_rad_s,
                                   rover.max_linear_acceleration_m_s2,
                                   rover.max_angular_acceleration_rad_s2),
        pose_rate_hz=1.0 / env.dt_s,
        pocket_near_m=step_m if radius is not None and filt.pocket_escape else None,
        arrival_half_size_m=arrival,
    )


_DEFAULT_SECTIONS: dict[str, Any] = {"env": EnvConfig(), "rover": RoverConfig(), "filter": FilterConfig()}


def _culprit(sections: dict[str, Any], keys: tuple[str, ...]) -> str:
    """The key an error about a combination names: the first of ``keys`` (the settings the
    combination depends on, most likely culprit first) whose value differs from its default, i.e.
    one the user set; else the first. A default configuration passes every check, so some key
    of a refused combination was changed."""
    for key in keys:
        section, _, name = key.partition(".")
        if getattr(sections[section], name) != getattr(_DEFAULT_SECTIONS[section], name):
            return key
    return keys[0]


def _value(sections: dict[str, Any], key: str) -> Any:
    section, _, name = key.partition(".")
    return getattr(sections[section], name)


def _episode_cycles(sections: dict[str, Any], step_m: float, turn: float) -> int:
    """F1's time limit (:func:`f1_max_cycles`), or :class:`ConfigError` when it would exceed
    :data:`MAX_EPISODE_CYCLES` (estimated in floats first, so that no ratio overflows)."""
    env = sections["env"]
    radius = env.guarded_radius_m
    if turn > 0:
        per_drive = step_m / radius / turn if radius > 0 else 0.0
        estimate = env.max_steps * (1.0 + per_drive) + math.pi / turn
    else:  # a turn rate so small that ω·Δt rounds to 0
        estimate = math.inf
    if not estimate <= MAX_EPISODE_CYCLES:  # also inf and nan
        key = _culprit(sections, ("rover.max_turn_rate_deg_s", "env.max_steps", "env.dt_s",
                                  "env.boulder_radius_m", "env.clearance_m", "env.speed_m_s"))
        raise ConfigError(key, f"= {quote(_value(sections, key))} makes F1's time limit about "
                          f"{estimate:.3g} control cycles (the first half turn, pi / (omega dt), plus "
                          f"env.max_steps drive cycles and their turns), more than {MAX_EPISODE_CYCLES}; "
                          "raise rover.max_turn_rate_deg_s or lower env.max_steps")
    if radius > 0:
        return f1_max_cycles(env.max_steps, step_m, radius, turn)
    return env.max_steps + math.ceil(math.pi / turn)


_PLACEMENT_KEYS = ("env.num_boulders", "env.min_boulder_separation_m", "env.map_size_m",
                   "env.placement_margin_m", "env.min_target_distance_m")
"""The settings the placement of a scenario depends on, in the order an error names them."""


@functools.lru_cache(maxsize=256)
def check_placement(env: EnvConfig) -> None:
    """:class:`ConfigError` when the placement rules leave no room, naming the setting the user
    changed (:func:`_culprit`): more boulders than disks of diameter ``min_boulder_separation_m``
    can be packed into the placement square with the start and the target (the packing bound of
    :func:`marsnav.env.scenario.packing_problem`, a proof), or a target distance beyond the
    square's diagonal (:func:`~marsnav.env.scenario.target_problem`). A proof only, so a configuration is never refused that could run: the
    rules also bind explicit scenarios (``marsnav world --scenario``, ``sim --world``), which need
    no sampling. Between what rejection sampling manages and the bound (11 to 20 boulders on the
    default map) :func:`~marsnav.env.scenario.sample_scenarios` gives up with its own one-line
    error naming its budget.

    Cached per rules: every :class:`~marsnav.system.config.SystemConfig` runs :func:`derive`.
    """
    sections = {"env": env}
    for problem, keys in ((packing_problem(env), _PLACEMENT_KEYS),
                          (target_problem(env), ("env.min_target_distance_m", "env.map_size_m",
                                                 "env.placement_margin_m"))):
        if problem is not None:
            key = _culprit(sections, keys)
            raise ConfigError(key, f"= {quote(_value(sections, key))} leaves the placement rules no room: "
                              f"{problem}")


def _check_filter(sections: dict[str, Any], radius: float, wall: float) -> None:
    env, filt = sections["env"], sections["filter"]
    if radius < env.guarded_radius_m:
        key = _culprit(sections, ("filter.footprint_m", "env.clearance_m"))
        raise ConfigError(key,
                          f"gives a guarded radius of {radius:.3f} m, less than the env's rule "
                          f"env.boulder_radius_m + env.clearance_m = {env.guarded_radius_m:.3f} m: the "
                          "filter would let the rover break the clearance rule; raise filter.footprint_m")
    if env.num_boulders >= 2 and 2 * radius >= env.min_boulder_separation_m:
        keys = (("filter.pose_error_m", "filter.footprint_m", "env.boulder_radius_m",
                 "env.min_boulder_separation_m", "env.speed_m_s", "env.dt_s", "rover.execution",
                 "rover.align_tolerance_deg") if filt.mode == "deployment" else
                ("env.clearance_m", "env.boulder_radius_m", "env.min_boulder_separation_m"))
        raise ConfigError(_culprit(sections, keys),
                          f"makes the guarded radius {radius:.3f} m: two boulders "
                          f"env.min_boulder_separation_m = {env.min_boulder_separation_m} m apart "
                          "would leave no gap to drive through; lower it, env.boulder_radius_m or "
                          "filter.footprint_m")
    if wall >= env.placement_margin_m:
        key = _culprit(sections, ("filter.pose_error_m", "env.placement_margin_m", "env.speed_m_s",
                                  "env.dt_s", "rover.execution", "rover.align_tolerance_deg"))
        raise ConfigError(key,
                          f"makes the wall margin {wall:.3f} m, at least env.placement_margin_m = "
                          f"{env.placement_margin_m} m: a legal start would lie outside the safe set")
