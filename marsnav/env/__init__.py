"""The assignment's rover environment: rules, scenarios, observations, the single and batched env.

The rules, scenarios and observations are numpy only (the deployed ROS nodes import them); the
Gymnasium env and the SB3 batched env load on first use.
"""

from marsnav.env.config import DEFAULT_CONFIG, ConfigError, EnvConfig, RewardConfig
from marsnav.env.rules import EVENT_LABELS, Event, nearest_obstacle
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenario, sample_scenarios

__all__ = [
    "DEFAULT_CONFIG", "EVENT_LABELS", "ConfigError", "EnvConfig", "Event", "MarsRoverEnv",
    "MarsRoverVecEnv", "RewardConfig", "Scenario", "ScenarioBatch", "nearest_obstacle",
    "sample_scenario", "sample_scenarios",
]


def __getattr__(name: str):
    # Gymnasium (single env) and Stable-Baselines3 + torch (batched env) are not part of the
    # deployed install; import them only when asked for.
    if name == "MarsRoverEnv":
        from marsnav.env.rover_env import MarsRoverEnv

        return MarsRoverEnv
    if name == "MarsRoverVecEnv":
        from marsnav.env.vec_env import MarsRoverVecEnv

        return MarsRoverVecEnv
    raise AttributeError(f"module 'marsnav.env' has no attribute {name!r}")
