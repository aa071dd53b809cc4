"""The rules of the world, as data: the ``env`` section of the system configuration.

Every number of the assignment's environment lives here once, as a default of
:class:`EnvConfig`; :class:`marsnav.system.SystemConfig` holds it beside the rover's and the
filter's settings, so that a sweep (say 8 boulders, or a 0.3 m/s rover) changes every fidelity at
once. This module is the bottom of the package: it imports nothing of marsnav.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
from dataclasses import dataclass
from typing import Any

QUOTE_LIMIT = 200
"""The most characters of a user's value (or key) an error message quotes: enough to recognise
it, never the megabytes a hostile file can hold (an error is one readable line)."""
_QUOTE_DIGITS = 60
"""Integers longer than this are described by their length: ``repr`` of a huge int is slow (and
refused beyond 4300 digits), and no setting needs more digits than this."""


def clip(text: str, limit: int = QUOTE_LIMIT) -> str:
    """``text`` cut to ``limit`` characters (its head and tail kept, the length said)."""
    text = str(text)
    if len(text) <= limit:
        return text
    keep = max(limit - 30, 10)
    return f"{text[:keep * 2 // 3]}…[{len(text)} characters]…{text[-(keep // 3):]}"


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` for an error message, at most about ``limit`` characters, in time bounded
    by ``limit`` whatever ``value`` holds (nested containers are cut by :mod:`reprlib` before they
    are rendered: an aliased YAML list of 10⁹ items must not be printed to be refused).

    This is the one helper every error that quotes a user's value goes through."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 3.33 * _QUOTE_DIGITS:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    return clip(_REPR.repr(value), limit)


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxset = 2, 6, 6, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = QUOTE_LIMIT, QUOTE_LIMIT, _QUOTE_DIGITS


class ConfigError(ValueError):
    """A setting that cannot be used, named by its dotted key (``env.speed_m_s``).

    The key is clipped (:func:`clip`): a key a file made up can be any length."""

    def __init__(self, key: str, message: str) -> None:
        key = clip(key)
        super().__init__(f"{key} {message}")
        self.key = key


@dataclass(frozen=True)
class Range:
    """The physically sane values of one numeric setting: ``low ≤ value ≤ high`` (``low <
    value`` when ``open_low``), with why. Every numeric setting has one (:data:`ENV_RANGES`,
    :data:`marsnav.system.sections.ROVER_RANGES`, ``FILTER_RANGES``), so that no setting reaches
    the arithmetic as ``inf``, ``nan``, a 400-digit integer or a denormal that divides to ``inf``;
    :mod:`marsnav.system.derived` bounds what they imply together."""

    low: float
    high: float
    why: str
    open_low: bool = False
    integer: bool = False

    def text(self) -> str:
        """The rule in words, e.g. ``a finite number > 0 and at most 100``."""
        if self.integer:
            return f"an integer >= {self.low:g} and at most {self.high:g}"
        if self.low == 0:
            return f"a finite number {'>' if self.open_low else '>='} 0 and at most {self.high:g}"
        return f"a finite number > 0, at least {self.low:g} and at most {self.high:g}"

    def check(self, key: str, value: Any) -> None:
        """:class:`ConfigError` naming ``key`` unless ``value`` lies in the range."""
        if self.integer:
            ok = isinstance(value, int) and not isinstance(value, bool) and self.low <= value <= self.high
        else:
            # int and float compare exactly in Python (no conversion, so no overflow), and a NaN
            # fails every comparison.
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  and (self.low < value if self.open_low else self.low <= value) and value <= self.high)
        if not ok:
            raise ConfigError(key, f"must be {self.text()} ({self.why}), got {quote(value)}")


def no_room(margin_m: float, map_size_m: float) -> str | None:
    """Why a margin kept from every side of a square map leaves nothing inside it (``2·margin ≥
    side``: the placement margin, the filter's wall margin), or None when it leaves room."""
    if 2 * margin_m >= map_size_m:
        return f"leaves no room on a {map_size_m} m map; use a margin below {map_size_m / 2}"
    return None


@dataclass(frozen=True)
class EnvConfig:
    """The assignment's rules (defaults) and every knob a campaign may sweep.

    Units are metres, seconds and metres per second. Each numeric setting's sane range, and why,
    is in :data:`ENV_RANGES`.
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
        for name, bound in ENV_RANGES.items():
            bound.check(f"env.{name}", getattr(self, name))
        crowded = no_room(self.placement_margin_m, self.map_size_m)
        if crowded:
            raise ConfigError("env.placement_margin_m", f"= {self.placement_margin_m} {crowded}")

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



_MAX_MAP_M = 10_000.0
"""The largest map (10 km): a rover at 0.5 m/s needs 5.5 h to cross it, far beyond any
episode; the filter's and the oracle's tolerances are absolute (1e-9..1e-12 m), so coordinates
must stay within a few orders of magnitude of metres."""
_PLACEMENT_BUDGET = 1000
"""The most tries per object and restarts per scenario: a placement that cannot succeed costs
tries × restarts draws per object before it is reported (1000 × 1000: about a minute)."""

# Why each range (the message quotes the short reason):
# * lengths: up to the largest map (or its half, its diagonal), see _MAX_MAP_M;
# * num_boulders: the observation, the obstacle detector and the filter need a nearest boulder;
#   the exact QP enumerates the vertices of pairs of its k + 4 rows (work ∝ k²) and a block of
#   10 000 scenarios holds k·160 kB of centres; 100 keeps both small;
# * speed_m_s: from 1 mm/s (times are length / v, which a denormal speed turns into inf) to
#   100 m/s, faster than any rover drives;
# * dt_s: from a 1 kHz control cycle to one decision an hour (PosePublisher runs at 1/dt_s);
# * max_steps: 27.8 h at 1 Hz; the closed loop keeps each live rover's path (16 B per step);
# * the placement budget: see _PLACEMENT_BUDGET.
ENV_RANGES: dict[str, Range] = {
    "map_size_m": Range(0.0, _MAX_MAP_M, "metres, a 10 km map at most", open_low=True),
    "rover_size_m": Range(0.0, 100.0, "metres", open_low=True),
    "target_half_size_m": Range(0.0, _MAX_MAP_M / 2, "metres", open_low=True),
    "num_boulders": Range(1, 100, "the rules need a nearest boulder; the filter's work grows as "
                          "the square of the count", integer=True),
    "boulder_radius_m": Range(0.0, _MAX_MAP_M / 2, "metres"),
    "clearance_m": Range(0.0, _MAX_MAP_M / 2, "metres"),
    "speed_m_s": Range(0.001, 100.0, "m/s, from 1 mm/s to faster than any rover drives"),
    "dt_s": Range(0.001, 3600.0, "seconds, from a 1 kHz cycle to one an hour"),
    "max_steps": Range(1, 100_000, "27.8 h at 1 Hz", integer=True),
    "min_target_distance_m": Range(0.0, _MAX_MAP_M * math.sqrt(2), "metres"),
    "min_boulder_separation_m": Range(0.0, _MAX_MAP_M * math.sqrt(2), "metres"),
    "placement_margin_m": Range(0.0, _MAX_MAP_M / 2, "metres"),
    "max_placement_tries": Range(1, _PLACEMENT_BUDGET, "a hopeless placement costs tries × restarts "
                                 "draws before it is reported", integer=True),
    "max_placement_restarts": Range(1, _PLACEMENT_BUDGET, "a hopeless placement costs tries × "
                                    "restarts draws before it is reported", integer=True),
}
"""The sane range of every numeric :class:`EnvConfig` setting, with why (checked on
construction, naming the key). What the settings imply together (the placement rules' room for
the boulders, F1's time limit) is checked by :func:`marsnav.system.derived.derive`."""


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
