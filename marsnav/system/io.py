"""Configuration files: YAML or JSON, read strictly.

A file holds any subset of the sections and settings (the rest keep their defaults)::

    env:    {speed_m_s: 0.3, boulder_radius_m: 1.2}
    rover:  {max_turn_rate_deg_s: 15, align_tolerance_deg: 1}
    filter: {mode: deployment, gamma: 0.5, pose_error_m: 0.05}

A ``.json`` file is read as JSON, anything else as YAML with PyYAML's safe loader (no objects
from data); a key given twice is an error rather than a silent "last one wins", and a YAML alias,
a file that is not a regular file or larger than 64 KiB is refused (:mod:`marsnav.system.reading`).

A command that runs a policy runs with :func:`resolve_config`: the user's configuration, which the
policy's training configuration may only make more conservative
(:mod:`marsnav.system.safety_settings`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marsnav.env.config import ConfigError
from marsnav.system.config import SystemConfig
from marsnav.system.reading import parse_config_data, read_config_file
from marsnav.system.safety_settings import conservative_config


def _parse(text: str, source: str) -> Any:
    """The data in ``text``: JSON when ``source`` ends in ``.json``, else YAML, read strictly and
    in bounded time (:mod:`marsnav.system.reading`: no aliases, duplicate or non-name keys)."""
    return parse_config_data(text, source)


def parse_config_text(text: str, source: str) -> SystemConfig:
    """The configuration in ``text`` (JSON when ``source`` ends in ``.json``, else YAML)."""
    return SystemConfig.from_dict(_parse(text, source), source)


@dataclass(frozen=True)
class UserConfig:
    """The user's configuration: a ``--config`` file over the defaults, or the defaults."""

    config: SystemConfig
    given: frozenset[str]
    """The dotted keys the file set (``rover.execution``); empty for the defaults."""
    source: str
    """``--config FILE``, or ``the defaults``."""


def _given_keys(data: Any) -> frozenset[str]:
    """The dotted keys of a configuration mapping :meth:`SystemConfig.from_dict` accepted."""
    if not isinstance(data, Mapping):
        return frozenset()
    return frozenset(f"{section}.{name}" for section, values in data.items()
                     if isinstance(values, Mapping) for name in values)


def _read_text(path: Path) -> str:
    """The file's text; a path that is missing or not a regular file (never opened if it is a
    FIFO) or a file too large for a configuration is refused (:func:`read_config_file`)."""
    return read_config_file(path)


def read_user_config(path: str | os.PathLike[str] | None) -> UserConfig:
    """The user's configuration from a YAML or JSON file (``None``: the defaults), with the keys
    it set; raises as :func:`load_config` does."""
    if path is None:
        return UserConfig(SystemConfig(), frozenset(), "the defaults")
    path = Path(path)
    data = _parse(_read_text(path), str(path))
    return UserConfig(SystemConfig.from_dict(data, str(path)), _given_keys(data), f"--config {path}")


def load_config(path: str | os.PathLike[str] | None) -> SystemConfig:
    """The configuration in a YAML or JSON file (``None``: the defaults).

    Raises:
        FileNotFoundError: the file does not exist.
        ConfigError: it does not parse, or names an unknown key, a wrong type or an infeasible
            combination (the message names the key).
    """
    return read_user_config(path).config


def resolve_config(path: str | os.PathLike[str] | None, policy_config: SystemConfig | None = None,
                   filter_mode: str | None = None, policy_source: str = "the policy") -> SystemConfig:
    """The configuration a command that runs a policy runs with.

    The user's configuration (the ``--config`` file at ``path``, else the defaults, whose filter
    is the deployment filter) merged with ``policy_config``, the policy's training configuration
    (:func:`marsnav.system.safety_settings.conservative_config`: each safety setting the more
    conservative of the two, every other setting the file's where it sets it, else the
    policy's); then ``filter_mode``, the command line's explicit ``--filter MODE``, if given. A
    policy never lowers the filter: a run without one needs ``filter_mode="none"``, and a file
    whose ``filter.mode`` is ``none`` is refused for a policy unless ``--filter`` says so (so
    that an unfiltered run is always the command line's word, which its summary records)."""
    user = read_user_config(path)
    if policy_config is not None and filter_mode is None and user.config.filter.mode == "none":
        raise ConfigError("filter.mode", f"is none in {path}, but a policy runs without the safety filter "
                          "only on an explicit --filter none (its summary and console then say so); pass "
                          f"--filter none, or remove filter.mode from {path}")
    config = conservative_config(user.config, policy_config, user.given, policy_source)
    if filter_mode is not None and filter_mode != config.filter.mode:
        config = config.replace(**{"filter.mode": filter_mode})
    return config


def dump_config(config: SystemConfig) -> str:
    """JSON text of ``config`` (what ``marsnav config show`` prints and policies store)."""
    return json.dumps(config.to_dict(), indent=2)
