"""The assignment's rover environment: rules, scenarios, observations and the single env.

The rules, scenarios and observations are numpy only (the deployed ROS nodes import them); the
Gymnasium env loads on first use. The batched env is
:class:`marsnav.compose.rover_vec_env.MarsRoverVecEnv` (it is built with the control stack).
"""

from marsnav.env.config import DEFAULT_CONFIG, ConfigError, EnvConfig, RewardConfig
from marsnav.env.rules import EVENT_LABELS, Event, nearest_obstacle
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenario, sample_scenarios

__all__ = [
    "DEFAULT_CONFIG", "EVENT_LABELS", "ConfigError", "EnvConfig", "Event", "MarsRoverEnv",
    "RewardConfig", "Scenario", "ScenarioBatch", "nearest_obstacle",
    "sample_scenario", "sample_scenarios",
]


def __getattr__(name: str):
    # Gymnasium is not part of the deployed install; import the single env only when asked for.
    if name == "MarsRoverEnv":
        from marsnav.env.rover_env import MarsRoverEnv

        return MarsRoverEnv
    raise AttributeError(f"module 'marsnav.env' has no attribute {name!r}")
