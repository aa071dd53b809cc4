"""The system configuration (docs/ARCHITECTURE.md, "One configuration").

* :class:`SystemConfig` (sections ``env``, ``rover``, ``filter``, ``disturbance``), :func:`load_config`;
* :mod:`~marsnav.system.derived`: every number computed from the settings.

What is built from it (filter, controller, stack, plants, :func:`rollout`) is
:mod:`marsnav.compose`.
"""

from marsnav.env.config import ConfigError
from marsnav.system.config import DisturbanceConfig, FilterConfig, RoverConfig, SystemConfig
from marsnav.system.io import load_config

__all__ = ["ConfigError", "DisturbanceConfig", "FilterConfig", "RoverConfig", "SystemConfig", "load_config"]
