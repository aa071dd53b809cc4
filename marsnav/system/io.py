"""Configuration files: YAML or JSON, read strictly.

A file holds any subset of the sections and settings (the rest keep their defaults)::

    env:    {speed_m_s: 0.3, boulder_radius_m: 1.2}
    rover:  {max_turn_rate_deg_s: 15, align_tolerance_deg: 1}
    filter: {mode: deployment, gamma: 0.5, pose_error_m: 0.05}

YAML is read with PyYAML's safe loader (no objects from data), and a key given twice is an error
rather than a silent "last one wins".
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import yaml

from marsnav.env.config import ConfigError
from marsnav.system.config import SystemConfig


class _StrictLoader(yaml.SafeLoader):
    """The safe loader, refusing duplicate keys."""


def _mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise ConfigError(str(key), f"is given twice (line {key_node.start_mark.line + 1})")
        seen[key] = loader.construct_object(value_node, deep=deep)
    return seen


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def parse_config_text(text: str, source: str) -> SystemConfig:
    """The configuration in ``text`` (YAML, of which JSON is a subset)."""
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(source, f"is not valid YAML or JSON{where}: "
                          f"{getattr(error, 'problem', None) or error}") from None
    return SystemConfig.from_dict(data, source)


def load_config(path: str | os.PathLike[str] | None) -> SystemConfig:
    """The configuration in a YAML or JSON file (``None``: the defaults).

    Raises:
        FileNotFoundError: the file does not exist.
        ConfigError: it does not parse, or names an unknown key, a wrong type or an infeasible
            combination (the message names the key).
    """
    if path is None:
        return SystemConfig()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"configuration file {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(str(path), "is not a UTF-8 text file") from None
    return parse_config_text(text, str(path))


def resolve_config(path: str | os.PathLike[str] | None, policy_config: SystemConfig | None = None) -> SystemConfig:
    """The configuration a command runs with: the ``--config`` file when one is given, else the
    one the policy was trained with, else the defaults."""
    if path is not None:
        return load_config(path)
    return policy_config if policy_config is not None else SystemConfig()


def dump_config(config: SystemConfig) -> str:
    """JSON text of ``config`` (what ``marsnav config show`` prints and policies store)."""
    return json.dumps(config.to_dict(), indent=2)
