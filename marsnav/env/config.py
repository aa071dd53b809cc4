"""The rules of the world, as data: the ``env`` section of the system configuration.

Every number of the assignment's environment lives here once, as a default of
:class:`EnvConfig`; :class:`marsnav.system.SystemConfig` holds it beside the rover's and the
filter's settings, so that a sweep (say 8 boulders, or a 0.3 m/s rover) changes every fidelity at
once. This module is the bottom of the package: it imports nothing of marsnav.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any


class ConfigError(ValueError):
    """A setting that cannot be used, named by its dotted key (``env.speed_m_s``)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key} {message}")
        self.key = key


@dataclass(frozen=True)
class EnvConfig:
    """The assignment's rules (defaults) and every knob a campaign may sweep.

    Units are metres, seconds and metres per second.
    """

    map_size_m: float = 25.0
    """Side of the square map ``[0, map_size_m]²``; the rover leaves the map when its centre does."""
    rover_size_m: float = 2.0
    """Side of the square rover (drawn; the rules act on its centre, as the assignment says)."""
    target_half_size_m: float = 1.0
    """Half side of the axis-aligned target square: reached when ``max(|x−xT|, |y−yT|) ≤`` this."""
    num_boulders: int = 6
    """Number of circular boulders."""
    boulder_radius_m: float = 1.0
    """Radius of each boulder."""
    clearance_m: float = 1.0
    """A hit is ``‖x − c‖ − boulder_radius_m < clearance_m`` (the centre came too close to an edge)."""
    speed_m_s: float = 0.5
    """Constant rover speed ``v``; with a safety filter in the loop the speed is at most this."""
    dt_s: float = 1.0
    """Time step ``Δt``."""
    max_steps: int = 200
    """Episode length limit: step ``max_steps`` truncates (``timeout``)."""
    min_target_distance_m: float = 12.5
    """The target centre lies more than this from the rover start."""
    min_boulder_separation_m: float = 6.8
    """Each boulder centre lies more than this from every other boulder, the target and the start."""
    placement_margin_m: float = 1.0
    """Object centres are drawn uniformly in ``[margin, map_size_m − margin]²``."""
    max_placement_tries: int = 200
    """Rejection-sampling budget per object before a scenario is redrawn from scratch."""
    max_placement_restarts: int = 200
    """Number of whole-scenario redraws before placement gives up with an error."""

    def __post_init__(self) -> None:
        for name in ("map_size_m", "rover_size_m", "target_half_size_m", "speed_m_s", "dt_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"env.{name}", f"must be a finite number > 0, got {value!r}")
        for name in ("boulder_radius_m", "clearance_m", "min_target_distance_m",
                     "min_boulder_separation_m", "placement_margin_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"env.{name}", f"must be a finite number >= 0, got {value!r}")
        for name in ("num_boulders", "max_steps", "max_placement_tries", "max_placement_restarts"):
            value = getattr(self, name)
            lowest = 0 if name == "num_boulders" else 1
            if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
                raise ConfigError(f"env.{name}", f"must be an integer >= {lowest}, got {value!r}")
        if 2 * self.placement_margin_m >= self.map_size_m:
            raise ConfigError("env.placement_margin_m",
                              f"= {self.placement_margin_m} leaves no room on a {self.map_size_m} m "
                              f"map; use a margin below {self.map_size_m / 2}")

    @property
    def guarded_radius_m(self) -> float:
        """Boulder radius plus clearance: the disk the rover centre must stay out of (2 m)."""
        return self.boulder_radius_m + self.clearance_m

    @property
    def step_length_m(self) -> float:
        """Distance covered in one full-speed step (0.5 m)."""
        return self.speed_m_s * self.dt_s

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some rules changed, naming any argument that is not a rule."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise TypeError(f"unknown environment argument(s) {unknown}; the rules are {sorted(known)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)



@dataclass(frozen=True)
class RewardConfig:
    """Reward weights of :func:`marsnav.env.rules.reward` (the shipped policies' design).

    The ratios are the design; the scale (a tenth of "one step straight at the target is worth
    1") keeps returns of order 1–5: actor and critic share one optimiser and one gradient-norm
    clip, and with returns of 10–60 the critic's gradient filled the clip and starved the actor.
    """

    progress: float = 0.1
    """Per full step of distance gained towards the target square: the dense signal that teaches
    "go to the target"; potential-based, so it does not change which route is best."""
    step_penalty: float = 0.05
    """Paid every control cycle: progress alone pays a detour as much as the straight route once
    the target is reached; this makes every extra cycle (a turn in place included) cost. Half a
    step's progress: the assignment asks for the target "as quickly as possible", and a smaller
    penalty leaves the time a route costs lost in the noise of PPO's advantages."""
    success_bonus: float = 1.0
    """Paid on reaching the target: worth far more than any detour costs."""
    collision_penalty: float = 1.0
    """Paid on a hit (only reachable without a filter, or with one smaller than the rule)."""
    out_of_bounds_penalty: float = 1.0
    """Paid on leaving the map: as bad as a hit."""
    correction_penalty: float = 0.1
    """Per unit of filter correction ``‖w* − w_nom‖ / v`` (0 without a filter). One step's
    progress for a full correction, so the policy plans its own clearance and the filter is a
    backstop rather than a wall to slide along, without paying for clearance with detours."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


DEFAULT_CONFIG = EnvConfig()
