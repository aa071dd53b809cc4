"""The assignment's rover environment: rules, scenarios, the single env and the batched env."""

from marsnav.env.config import DEFAULT_CONFIG, EnvConfig, RewardConfig
from marsnav.env.rover_env import MarsRoverEnv
from marsnav.env.rules import EVENT_LABELS, Event, nearest_obstacle
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenario, sample_scenarios

__all__ = [
    "DEFAULT_CONFIG", "EVENT_LABELS", "EnvConfig", "Event", "MarsRoverEnv", "MarsRoverVecEnv",
    "RewardConfig", "Scenario", "ScenarioBatch", "nearest_obstacle", "sample_scenario",
    "sample_scenarios",
]


def __getattr__(name: str):
    # The batched env needs Stable-Baselines3 (and so torch); the deployed path must not.
    if name == "MarsRoverVecEnv":
        from marsnav.env.vec_env import MarsRoverVecEnv

        return MarsRoverVecEnv
    raise AttributeError(f"module 'marsnav.env' has no attribute {name!r}")
