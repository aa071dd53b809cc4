"""Gymnasium registration, kept apart from the class (``import marsnav`` runs it when Gymnasium
is installed; the deployed install has no Gymnasium and needs no registration)."""

ENV_ID = "marsnav/MarsRover-v0"


def register() -> None:
    try:
        import gymnasium as gym
    except ImportError:
        return
    if ENV_ID not in gym.registry:
        # No TimeLimit wrapper: the env truncates at max_steps itself, as its own rule.
        gym.register(id=ENV_ID, entry_point="marsnav.env.rover_env:MarsRoverEnv")
