"""Gymnasium registration, kept apart from the class (``import marsnav`` runs it)."""

import gymnasium as gym

ENV_ID = "marsnav/MarsRover-v0"


def register() -> None:
    if ENV_ID not in gym.registry:
        # No TimeLimit wrapper: the env truncates at max_steps itself, as its own rule.
        gym.register(id=ENV_ID, entry_point="marsnav.env.rover_env:MarsRoverEnv")
