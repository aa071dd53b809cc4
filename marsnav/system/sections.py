"""The rover's and the filter's sections of the system configuration (see :mod:`marsnav.system.config`)."""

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
