"""The system configuration: every setting of the rover system, written once.

:class:`SystemConfig` has four sections, each a frozen dataclass whose defaults are the
assignment's values (or the shipped design's where the assignment is silent):

* ``env`` (:class:`marsnav.env.EnvConfig`): the rules of the map, the boulders and the
  assignment's kinematics (speed, time step, episode length);
* ``rover`` (:class:`RoverConfig`): how the deployed rover turns a velocity into wheel commands
  (execution rule, turn rate, alignment tolerance, DiffDrive's acceleration limits);
* ``filter`` (:class:`FilterConfig`): which safety filter guards the rover, its CBF rate and the
  error budget of the deployment margin;
* ``disturbance`` (:class:`DisturbanceConfig`): pose measurement errors, actuation errors,
  command latency and the physics' wheel friction that a run injects to measure the stack under
  them (every default neutral: today's exact world).

Every derived number (guarded radius, heading and wall margins, the F1 cycle limit, DiffDrive's
limits in the SDF, the ROS parameters) is computed from these by :mod:`marsnav.system.derived`,
and every component is built from them by :mod:`marsnav.compose.factory`. A configuration that
cannot be run safely is refused when it is constructed, naming the key to change.

``SystemConfig.from_dict`` is strict: an unknown key, a wrong type, a number outside its sane
range (:data:`RANGES`, with why) or an infeasible combination is a :class:`ConfigError` that
names the key (``rover.align_tolerance_deg``), never ignored; an error quotes at most a few
hundred characters of the value (:func:`marsnav.env.config.quote`).
See docs/ARCHITECTURE.md ("Configuration") for what each setting touches.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from marsnav.env.config import ENV_RANGES, ConfigError, EnvConfig, Range, quote
from marsnav.system.derived import Derived, derive
from marsnav.system.sections import (
    DISTURBANCE_RANGES,
    EXECUTION_MODES,
    FILTER_MODES,
    FILTER_RANGES,
    ROVER_RANGES,
    DisturbanceConfig,
    FilterConfig,
    RoverConfig,
)

__all__ = ["EXECUTION_MODES", "FILTER_MODES", "RANGES", "SECTIONS", "DisturbanceConfig", "FilterConfig",
           "RoverConfig", "SystemConfig"]

SECTIONS: dict[str, type] = {"env": EnvConfig, "rover": RoverConfig, "filter": FilterConfig,
                             "disturbance": DisturbanceConfig}
RANGES: dict[str, Range] = {f"{section}.{name}": bound for section, table in
                            (("env", ENV_RANGES), ("rover", ROVER_RANGES), ("filter", FILTER_RANGES),
                             ("disturbance", DISTURBANCE_RANGES))
                            for name, bound in table.items()}
"""Every numeric setting's sane range under its dotted key: the sections' tables in one view
(each section checks its own on construction)."""


@dataclass(frozen=True)
class SystemConfig:
    """The whole system's settings (see the module docstring); derived values in ``.derived``."""

    env: EnvConfig = field(default_factory=EnvConfig)
    rover: RoverConfig = field(default_factory=RoverConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)

    def __post_init__(self) -> None:
        for name, kind in SECTIONS.items():
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(name, f"must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        latency, period = self.disturbance.command_latency_s, self.env.dt_s
        if latency >= period:
            # The previous command acts for the latency, the new one for the rest of the period.
            raise ConfigError("disturbance.command_latency_s", f"must be below env.dt_s = {period:g} s (the "
                              f"control period: the new command must act for part of it), got {quote(latency)}")
        # Derive once: it validates the combination (a config that exists can run safely).
        object.__setattr__(self, "_derived", derive(self.env, self.rover, self.filter))

    @property
    def derived(self) -> Derived:
        """Every number computed from the settings (:class:`marsnav.system.derived.Derived`)."""
        return self._derived  # type: ignore[attr-defined]

    # -- dictionaries ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    @classmethod
    def from_dict(cls, data: Any, source: str = "config") -> SystemConfig:
        """The configuration a (partial) nested mapping describes; missing keys keep their
        defaults. Raises :class:`ConfigError` naming the first bad key."""
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(source, f"must be a mapping of sections {', '.join(SECTIONS)}, "
                              f"got {type(data).__name__}")
        unknown = sorted(str(k) for k in data if k not in SECTIONS)
        if unknown:
            raise ConfigError(unknown[0], f"is not a section; the sections are {', '.join(SECTIONS)}")
        sections = {}
        for name, kind in SECTIONS.items():
            values = data.get(name, {})
            if values is None:
                values = {}
            if not isinstance(values, Mapping):
                raise ConfigError(name, f"must be a mapping of settings, got {type(values).__name__}")
            sections[name] = _section(kind, name, values)
        return cls(**sections)

    def replace(self, **overrides: Any) -> SystemConfig:
        """A copy with dotted keys changed: ``replace(**{"rover.align_tolerance_deg": 15})``;
        a whole section may be given too (``replace(env=EnvConfig(...))``)."""
        data = self.to_dict()
        for key, value in overrides.items():
            if key in SECTIONS and "." not in key:
                data[key] = (dataclasses.asdict(value) if dataclasses.is_dataclass(value)
                             else dict(value))
                continue
            section, _, name = key.partition(".")
            if section not in SECTIONS or not name:
                raise ConfigError(key, f"is not a setting; settings are written section.name, "
                                  f"sections {', '.join(SECTIONS)}")
            data[section][name] = value
        return SystemConfig.from_dict(data)

    def flat(self) -> dict[str, Any]:
        """``{"env.speed_m_s": 0.5, ...}``: every setting under its dotted key (ROS parameters)."""
        return {f"{section}.{name}": value for section, values in self.to_dict().items()
                for name, value in values.items()}

    @classmethod
    def from_flat(cls, values: Mapping[str, Any], source: str = "parameters") -> SystemConfig:
        """Inverse of :meth:`flat` (missing keys keep their defaults)."""
        nested: dict[str, dict[str, Any]] = {}
        for key, value in values.items():
            section, _, name = key.partition(".")
            if section not in SECTIONS or not name:
                raise ConfigError(key, f"in {source} is not a setting (section.name)")
            nested.setdefault(section, {})[name] = value
        return cls.from_dict(nested, source)


def _section(kind: type, section: str, values: Mapping[str, Any]) -> Any:
    """One section from a mapping: names checked, types checked, then the dataclass validates."""
    defaults = kind()
    fields = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(str(k) for k in values if k not in fields)
    if unknown:
        raise ConfigError(f"{section}.{unknown[0]}",
                          f"is not a setting of {section}; its settings are {', '.join(sorted(fields))}")
    checked = {name: _typed(f"{section}.{name}", value, getattr(defaults, name))
               for name, value in values.items()}
    return kind(**checked)


def _typed(key: str, value: Any, default: Any) -> Any:
    """``value`` as the type of ``default``: ints are accepted for floats, nothing else converts.
    (Ranges are the sections' own checks, :data:`RANGES`.)"""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(key, f"must be true or false, got {quote(value)}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"must be an integer, got {quote(value)}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"must be a number, got {quote(value)}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond float's range (about 1.8e308)
            raise ConfigError(key, f"must be a finite number, got {quote(value)}") from None
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(key, f"must be a string, got {quote(value)}")
        return value
    raise ConfigError(key, f"has an unsupported type {type(default).__name__}")  # a bug, not input
