"""The rover's, the filter's and the disturbance sections of the system configuration (see
:mod:`marsnav.system.config`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from marsnav.env.config import ConfigError, Range, quote
from marsnav.rover_spec import footprint
from marsnav.safety.cbf_filter import SOLVERS

EXECUTION_MODES = ("assignment", "certified")
FILTER_MODES = ("none", "assignment", "deployment")


def _choice(section: str, name: str, value: str, choices: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"{section}.{name}", f"must be one of {', '.join(choices)}, got {quote(value)}")


def _check_ranges(section: str, config: object, ranges: dict[str, Range]) -> None:
    for name, bound in ranges.items():
        bound.check(f"{section}.{name}", getattr(config, name))


@dataclass(frozen=True)
class RoverConfig:
    """How the deployed rover executes a safe velocity ``w*`` (fidelities F1–F3).

    The control period is the env's ``dt_s`` and the top speed the env's ``speed_m_s``: the
    deployed rover runs the assignment's 1 Hz cycle at the assignment's speed. Each numeric
    setting's sane range, and why, is in :data:`ROVER_RANGES`.
    """

    execution: str = "certified"
    """``certified`` (the default, the fastest certified rule): whenever the heading is within
    ``align_tolerance_deg`` of ``w*``, drive along the heading at the largest speed every CBF
    row certifies for that motion; otherwise turn in place. ``assignment``: the assignment's
    rule (§6): turn in place until the heading is within ``align_tolerance_deg`` of ``w*``, then
    drive straight at ``‖w*‖`` (with ``align_tolerance_deg: 1``, the assignment exactly)."""
    max_turn_rate_deg_s: float = 10.0
    """Largest commanded angular velocity (the assignment's 10°/s), also DiffDrive's limit."""
    align_tolerance_deg: float = 10.0
    """The rover drives only when ``|heading error| <`` this. The assignment's rule uses 1°;
    under ``certified`` execution a wider tolerance costs no safety (the filter certifies the
    heading actually driven), and 10° spares the turns that a policy's degree-sized changes of
    direction, or a short turn of the physics, would otherwise cost (docs/ARCHITECTURE.md §6)."""
    min_speed_fraction: float = 0.5
    """``certified`` only: drive only if the certified speed along the heading is at least this
    fraction of ``‖w*‖``; below it, turning towards ``w*`` is the faster way to make progress."""
    max_linear_acceleration_m_s2: float = 1.0
    """DiffDrive's linear acceleration limit: full speed in 0.5 s. The wheels carry about 65 % of
    the 4.14 kg rover's weight under Mars gravity, so with a tyre friction coefficient of 1 they
    push at most ``0.65·3.73 ≈ 2.4 m/s²`` before slipping; 1 m/s² leaves a factor 2.4 of grip.
    The start-up ramp costs ``v²/(2a)`` of travel, which the braking ramp returns."""
    max_angular_acceleration_deg_s2: float = 100.0
    """DiffDrive's angular acceleration limit: 10°/s is reached in 0.1 s, the wheels then
    accelerate tangentially at about 1 m/s², the same grip budget as the linear limit."""

    def __post_init__(self) -> None:
        _choice("rover", "execution", self.execution, EXECUTION_MODES)
        _check_ranges("rover", self, ROVER_RANGES)
        if self.align_tolerance_deg >= 90.0:
            raise ConfigError("rover.align_tolerance_deg", f"must be below 90 (degrees), got "
                              f"{quote(self.align_tolerance_deg)}; driving more than 90° off the "
                              "commanded direction moves away from it")

    @property
    def max_turn_rate_rad_s(self) -> float:
        return math.radians(self.max_turn_rate_deg_s)

    @property
    def align_tolerance_rad(self) -> float:
        return math.radians(self.align_tolerance_deg)

    @property
    def max_angular_acceleration_rad_s2(self) -> float:
        return math.radians(self.max_angular_acceleration_deg_s2)


def _footprint_circumradius_m() -> float:
    return footprint().circumradius_m


@dataclass(frozen=True)
class FilterConfig:
    """The CBF safety filter and the error budget of what it guards (numeric ranges:
    :data:`FILTER_RANGES`)."""

    mode: str = "deployment"
    """``none``: no filter. ``assignment``: guard the env's rule exactly (boulder radius +
    clearance around the reference point, no wall margin). ``deployment``: guard the physical
    rover: boulder radius + footprint circumradius + the margin for execution and pose errors."""
    gamma: float = 0.5
    """CBF rate ``γ`` in ``(0, 1]`` of ``h(x') ≥ (1 − γ)·h(x)``. Why 0.5 and not the least
    conservative 1: with 1 the wall row lets the rover land exactly on the wall, where one
    rounding of ``x + wΔt`` reads as out of bounds; 0.5 removes at most half the remaining
    barrier per step, so the filter starts braking about 1.2 m before a 2 m guarded circle and
    the rover slides round a boulder instead of meeting it head on, while the gaps between
    guarded disks stay passable. Smaller values brake far from obstacles for no safety gain."""
    pose_error_m: float = 0.05
    """``δ``: how far the pose the filter acts on may be from the true one (wheel slip while
    turning in place, contact jitter): a tenth of a 0.5 m step."""
    footprint_m: float = field(default_factory=_footprint_circumradius_m)
    """Largest distance from the reference point to any part of the rover (default: the lecture
    rover's chassis nose corners, :func:`marsnav.rover_spec.footprint`)."""
    solver: str = "exact"
    """QP back end: ``exact`` (batched active-set enumeration), ``osqp`` or ``cvxpy``."""
    pocket_escape: bool = True
    """Apply the pocket rule (:mod:`marsnav.safety.pockets`) before the filter: a rover within
    one step of a guarded circle that closes the gap to the wall margin, heading into that gap,
    is sent along the circle away from the wall. Without it such a rover waits in the corner
    until it times out. It changes only the nominal, so the filter's proof is untouched."""

    def __post_init__(self) -> None:
        _choice("filter", "mode", self.mode, FILTER_MODES)
        if not isinstance(self.pocket_escape, bool):
            raise ConfigError("filter.pocket_escape", f"must be true or false, got {quote(self.pocket_escape)}")
        _choice("filter", "solver", self.solver, SOLVERS)
        gamma = self.gamma
        if not (isinstance(gamma, (int, float)) and not isinstance(gamma, bool) and 0.0 < gamma <= 1.0):
            raise ConfigError("filter.gamma", f"must lie in (0, 1] (the discrete CBF condition "
                              f"h' >= (1 - gamma) h), got {quote(gamma)}")
        _check_ranges("filter", self, FILTER_RANGES)


# Why each range: a turn rate up to 10 turns a second (a slow one makes F1's time limit long,
# which derive bounds); the alignment tolerance below 90° (its own check says why); the
# accelerations from a rover that takes 500 s (linear) or 100 s (angular) to reach 0.5 m/s or
# 10°/s, to 100 g; the error budget and the footprint up to 100 m, beyond which derive's
# checks refuse them against the map anyway.
ROVER_RANGES: dict[str, Range] = {
    "max_turn_rate_deg_s": Range(0.0, 3600.0, "deg/s, up to 10 turns a second", open_low=True),
    "align_tolerance_deg": Range(0.0, 90.0, "degrees", open_low=True),
    "min_speed_fraction": Range(0.0, 1.0, "a fraction of the filtered speed"),
    "max_linear_acceleration_m_s2": Range(0.001, 1000.0, "m/s², up to 100 g"),
    "max_angular_acceleration_deg_s2": Range(0.1, 100_000.0, "deg/s²"),
}
"""The sane range of every numeric :class:`RoverConfig` setting (checked on construction)."""
FILTER_RANGES: dict[str, Range] = {
    "gamma": Range(0.0, 1.0, "the CBF rate of h' >= (1 - gamma) h", open_low=True),
    "pose_error_m": Range(0.0, 100.0, "metres"),
    "footprint_m": Range(0.0, 100.0, "metres"),
}
"""The sane range of every numeric :class:`FilterConfig` setting (checked on construction)."""


@dataclass(frozen=True)
class DisturbanceConfig:
    """Errors between what the control stack believes and what the rover does, injected in the
    closed loop (:mod:`marsnav.loop.disturbance`) to measure the stack under them: the decision
    (policy, pocket rule, filter, controller, stop-in-target rule) sees the *measured* pose,
    the plant moves the true rover, and the episode is judged on the *true* pose.

    Every setting's neutral value is today's exact world, and with every setting neutral no
    disturbance is inserted at all (results bit for bit those without this section): 0 for
    every key but ``wheel_friction_scale``, whose neutral value is 1. Draws are reproducible:
    the same configuration, scenarios and ``seed`` give the same episodes, each scenario's
    draws its own (keyed by the seed and the scenario, not by its row or its batch). Ranges:
    :data:`DISTURBANCE_RANGES`. Training (the ``VecEnv``) runs undisturbed; in the ROS graph (F3)
    the sim node injects them (docs/ROS.md, "Disturbances (F3)").
    """

    pose_noise_m: float = 0.0
    """Measurement error of the position: uniform in a disk of this radius (m), drawn anew
    every cycle."""
    pose_bias_m: float = 0.0
    """Adversarial position error of this size (m) every cycle: the measured position is pushed
    along the outward normal of the nearest constraint (away from the nearest guarded disk's
    centre, or inward from the nearest wall margin, whichever is nearer), so that the filter
    believes the rover safer than it is. Added to ``pose_noise_m``."""
    heading_noise_deg: float = 0.0
    """Measurement error of the heading: uniform in ``[−e, e]`` degrees, every cycle."""
    speed_scale_error: float = 0.0
    """Relative actuation error of the speed: each episode draws a factor uniform in
    ``[1 − e, 1 + e]`` per rover, which multiplies every commanded speed (F0: the velocity
    ``w*``; F1–F2: the forward speed). At F2 DiffDrive's limiter still caps the result."""
    turn_rate_scale_error: float = 0.0
    """Relative actuation error of the turn rate: a factor uniform in ``[1 − e, 1 + e]`` per
    rover and episode multiplies every commanded yaw rate (F1–F2; F0 has no heading)."""
    command_latency_s: float = 0.0
    """The previous command keeps acting for this long (s) into each control period, the new one
    for the rest; must be below ``env.dt_s``. At F2 the command switches at the physics step
    nearest this time. The first command of an episode follows a standing start."""
    pose_dropout: float = 0.0
    """Probability in ``[0, 1)`` that a cycle gets no new pose, so that the decision reuses the
    previous measured pose (the first cycle of an episode always gets one)."""
    wheel_friction_scale: float = 1.0
    """F2 only: multiplies the wheel–ground friction coefficient of the SDF world (the one key
    whose neutral value is 1: the world as today, written without a ``<friction>`` element)."""
    seed: int = 0
    """Seeds every disturbance draw (with each scenario's coordinates)."""

    def __post_init__(self) -> None:
        _check_ranges("disturbance", self, DISTURBANCE_RANGES)
        if self.pose_dropout >= 1.0:
            raise ConfigError("disturbance.pose_dropout", f"must be below 1 (a probability that a cycle "
                              f"gets no pose; at 1 no pose ever arrives), got {quote(self.pose_dropout)}")

    @property
    def neutral(self) -> bool:
        """True when every setting but ``seed`` is at its neutral value: no disturbance at all."""
        return self == DisturbanceConfig(seed=self.seed)

    @property
    def heading_noise_rad(self) -> float:
        return math.radians(self.heading_noise_deg)


# Why each range: position errors up to 100 m, the bound of every length in the filter section;
# the heading error up to a half turn (beyond, uniform in [−e, e] covers the circle twice);
# scale errors up to 1, so that a factor is never negative (a rover that drives backwards is a
# wiring fault, not an actuation error); the latency up to the longest control period (its own
# check bounds it by env.dt_s); the friction scale from 1 % (MuJoCo clamps a coefficient below
# 1e-5, and a tyre at 1 % cannot move the rover) to 100 times the world's; the seed an int64,
# as a ROS parameter holds it.
DISTURBANCE_RANGES: dict[str, Range] = {
    "pose_noise_m": Range(0.0, 100.0, "metres"),
    "pose_bias_m": Range(0.0, 100.0, "metres"),
    "heading_noise_deg": Range(0.0, 180.0, "degrees, up to a half turn"),
    "speed_scale_error": Range(0.0, 1.0, "a fraction: the factor lies in [1 - e, 1 + e]"),
    "turn_rate_scale_error": Range(0.0, 1.0, "a fraction: the factor lies in [1 - e, 1 + e]"),
    "command_latency_s": Range(0.0, 3600.0, "seconds, below env.dt_s"),
    "pose_dropout": Range(0.0, 1.0, "a probability below 1"),
    "wheel_friction_scale": Range(0.01, 100.0, "times the world's wheel-ground friction"),
    "seed": Range(0, 2**63 - 1, "a non-negative int64", integer=True),
}
"""The sane range of every :class:`DisturbanceConfig` setting (checked on construction)."""
