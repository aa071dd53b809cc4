"""The system configuration and what is built from it (docs/ARCHITECTURE.md, "Configuration").

* :class:`SystemConfig` (sections ``env``, ``rover``, ``filter``), :func:`load_config`;
* :mod:`~marsnav.system.derived`: every number computed from the settings;
* :mod:`~marsnav.system.factory`: the filter, the controller, the control stack and the tangent
  planner baseline;
* :mod:`~marsnav.system.fidelities`: the plant of each fidelity and :func:`rollout`.
"""

from marsnav.env.config import ConfigError
from marsnav.system.config import FilterConfig, RoverConfig, SystemConfig
from marsnav.system.factory import (
           FIDELITIES,
           build_controller,
           build_filter,
           build_stack,
           tangent_policy,
)
from marsnav.system.fidelities import make_plant, rollout
from marsnav.system.io import load_config

__all__ = ["FIDELITIES", "ConfigError", "FilterConfig", "RoverConfig", "SystemConfig", "build_controller",
           "build_filter", "build_stack", "load_config", "make_plant", "rollout", "tangent_policy"]
