"""The safety settings of a run: the user's, which a policy's training configuration may only tighten.

A policy's metadata records the configuration it was trained with. Its SHA-256 seal detects
corruption, not authorship (anyone can edit the metadata and re-seal it), so nothing in a policy
file may make a run less safe than the user's configuration (``--config``, else
:class:`~marsnav.system.config.SystemConfig`'s defaults, whose filter is the deployment filter).
:func:`conservative_config` is the one rule: for every safety setting (:data:`SAFETY_ORDER`) the
more conservative of the user's value and the policy's; for every setting of the ``disturbance``
section always the user's (:data:`USER_ONLY_SECTIONS`); for every other setting the user's where
the user set it, else the policy's (the task and the tuning it was trained for). A policy trained
without a filter therefore runs with the user's filter; running without one takes an explicit
``--filter none`` (see :func:`marsnav.system.io.resolve_config`), which the run announces
(:func:`unfiltered_warning`, :func:`filter_record`).
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

from marsnav.env.config import ConfigError
from marsnav.system.config import SystemConfig
from marsnav.system.sections import FILTER_MODES

FILTER_STRENGTH: dict[str, int] = {mode: rank for rank, mode in enumerate(FILTER_MODES)}
"""``none < assignment < deployment``: how much each filter mode guards (``assignment`` the env's
clearance rule around the reference point, ``deployment`` the physical footprint plus the error
margin, which is at least that: :func:`marsnav.system.derived.derive` refuses less)."""


@dataclass(frozen=True)
class SafetyOrder:
    """How one safety setting is ordered: ``pick(a, b)`` returns the more conservative value."""

    key: str
    more_conservative: str
    """``larger``, ``smaller`` or ``stronger`` (filter modes, :data:`FILTER_STRENGTH`)."""
    reason: str

    def pick(self, a: Any, b: Any) -> Any:
        choose: Callable[..., Any] = {"larger": max, "smaller": min}.get(self.more_conservative) or (
            lambda x, y: max(x, y, key=FILTER_STRENGTH.__getitem__))
        return choose(a, b)


SAFETY_ORDER: dict[str, SafetyOrder] = {order.key: order for order in (
    SafetyOrder("filter.mode", "stronger", "none < assignment < deployment: the stronger filter guards more"),
    SafetyOrder("filter.gamma", "smaller", "the CBF rate: a smaller gamma lets each step remove less of the "
                "barrier, so the filter brakes earlier"),
    SafetyOrder("filter.pose_error_m", "larger", "the pose-error budget of the deployment margin"),
    SafetyOrder("filter.footprint_m", "larger", "the rover's footprint circumradius the filter guards"),
    SafetyOrder("env.boulder_radius_m", "larger", "the rock the filter guards (and the world must hold)"),
    SafetyOrder("env.clearance_m", "larger", "the clearance rule (the assignment filter's margin)"),
    SafetyOrder("env.speed_m_s", "smaller", "the speed limit: shorter steps, smaller drift and chord-sag terms"),
    SafetyOrder("rover.max_turn_rate_deg_s", "smaller", "the turn-rate limit (also DiffDrive's)"),
    SafetyOrder("rover.max_linear_acceleration_m_s2", "smaller", "DiffDrive's limit: less demand on the "
                "tyres' grip (slip is pose error)"),
    SafetyOrder("rover.max_angular_acceleration_deg_s2", "smaller", "DiffDrive's limit: less demand on "
                "the tyres' grip"),
)}
"""The safety settings and their order. Every other setting is not ordered by safety: the task
(map, boulders, target, placement, episode length, the control period ``env.dt_s``, from which
every margin term is derived for the merged value), and choices the guarantee holds for either way
(``rover.execution``: both rules are covered, the margin grows by the heading drift under
``assignment``; ``rover.align_tolerance_deg``: a speed setting under the certified rule, and
under ``assignment`` the heading-drift term ``v·dt·tolerance`` is derived from the merged value;
``rover.min_speed_fraction``: the speed driven is certified whatever it is;
``filter.solver``: the solvers give the same answer; ``filter.pocket_escape``: it changes only the
nominal, before the filter)."""


USER_ONLY_SECTIONS: tuple[str, ...] = ("disturbance",)
"""Sections whose settings are always the user's, whatever a policy's metadata says: the
disturbances a run injects (:class:`~marsnav.system.sections.DisturbanceConfig`) are not safety
settings but the conditions of the experiment, which the user chooses (their file's values, else
the neutral defaults); a policy file must never disturb a run, nor hide a disturbance asked for."""


def conservative_config(user: SystemConfig, trained: SystemConfig | None,
                        given: Collection[str] = frozenset(), source: str = "the policy") -> SystemConfig:
    """The configuration a policy runs with: ``user`` (the user's configuration, default
    :class:`SystemConfig`'s) merged with ``trained`` (the policy's training configuration, None:
    ``user`` as it is).

    * each safety setting of :data:`SAFETY_ORDER` is the more conservative of the two:
      ``filter.mode`` the stronger (``none < assignment < deployment``); the larger
      ``filter.pose_error_m``, ``filter.footprint_m``, ``env.boulder_radius_m`` and
      ``env.clearance_m``; the smaller ``filter.gamma``, ``env.speed_m_s``,
      ``rover.max_turn_rate_deg_s``, ``rover.max_linear_acceleration_m_s2`` and ``rover.max_angular_acceleration_deg_s2``;
    * every setting of a :data:`USER_ONLY_SECTIONS` section (``disturbance.*``) is the user's,
      set or not;
    * every other setting is the user's when its dotted key is in ``given`` (the keys the user's
      file set), else the policy's.

    So metadata can add conservatism, never remove it: a policy trained without a filter, or
    edited to smaller margins or a higher speed and re-sealed, runs with at least the user's
    filter, margins and limits. A merged combination :func:`~marsnav.system.derived.derive`
    refuses (say margins that close the gaps between boulders) is a
    :class:`~marsnav.env.config.ConfigError` naming the key and ``source``.
    """
    if trained is None:
        return user
    mine, theirs = user.flat(), trained.flat()
    merged = {key: SAFETY_ORDER[key].pick(value, theirs[key]) if key in SAFETY_ORDER
              else value if key in given or key.partition(".")[0] in USER_ONLY_SECTIONS
              else theirs[key] for key, value in mine.items()}
    try:
        return SystemConfig.from_flat(merged, f"the merge with {source}")
    except ConfigError as error:
        detail = str(error).removeprefix(error.key).strip()
        raise ConfigError(error.key, f"{detail} (the configuration merged from yours and the training "
                          f"configuration of {source}, each safety setting the more conservative of the "
                          "two, cannot run)") from None


def filter_record(config: SystemConfig, explicit: str | None) -> dict[str, Any]:
    """What a run's summary says of its filter: ``mode``, and ``set_by``: ``--filter MODE`` when
    the command line chose it, else ``configuration`` (the user's, tightened by the policy's)."""
    return {"mode": config.filter.mode,
            "set_by": f"--filter {explicit}" if explicit is not None else "configuration"}


def unfiltered_warning(command: str, config: SystemConfig, how: str = "--filter none") -> str | None:
    """The one stderr line of a run without a safety filter (None for a filtered run)."""
    if config.filter.mode != "none":
        return None
    return (f"{command}: warning: running WITHOUT the safety filter ({how}): nothing keeps the rover "
            "clear of the boulders or on the map")


def parameter_config(parameters: SystemConfig, trained: SystemConfig | None,
                     source: str = "the policy") -> SystemConfig:
    """The ROS ``motion_command`` node's configuration: its parameters are the user's
    configuration with every key set (the parameters file gives each one), so only the safety
    settings of :data:`SAFETY_ORDER` can change, to the policy's where they are more
    conservative; ``filter.mode`` stays the parameter's, the node's explicit choice as ``--filter``
    is a command's (its default, ``config/marsnav.yaml``'s, is ``deployment``; ``marsnav deploy``
    passes its own resolved mode)."""
    merged = conservative_config(parameters, trained, frozenset(parameters.flat()), source)
    if merged.filter.mode == parameters.filter.mode:
        return merged
    return merged.replace(**{"filter.mode": parameters.filter.mode})
