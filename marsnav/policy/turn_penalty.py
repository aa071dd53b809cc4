"""A training-only reward term for the time the deployed rover spends turning in place.

The deployed rover cannot change heading while driving: each 1 Hz cycle it either drives (when
aligned within 1°) or turns in place at up to 10°/s (DESIGN.md §4). A policy whose direction
wobbles by a couple of degrees from step to step costs nothing in the assignment's kinematics but
one extra turning cycle per step in deployment (fidelity F1 roughly doubles the episode time).
:class:`TurnPenalty` charges, on every move, the turning cycles deployment would need to go from
the previous move's heading to this one's:

    cycles = 0 if |Δθ| ≤ 1°, else ceil(|Δθ| / 10°)          reward −= weight · cycles

The heading is that of the executed displacement (after the filter), read from consecutive
observations, so a filter correction that makes the rover turn is charged too. The first move of
an episode is free (the initial alignment is the same for every policy).
"""

from __future__ import annotations

import math

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn


class TurnPenalty(VecEnvWrapper):
    """Subtract ``weight`` per deployment turning cycle from the reward (see the module docstring).

    Args:
        venv: a VecEnv whose observations start with the rover position ``[x, y, ...]`` (m).
        weight: reward per turning cycle (in the env's reward units).
        tolerance_deg: heading changes up to this need no turn (the controller's 1° alignment).
        turn_per_cycle_deg: the most one cycle can turn (10°/s × 1 s).
    """

    def __init__(self, venv: VecEnv, weight: float, tolerance_deg: float = 1.0,
                 turn_per_cycle_deg: float = 10.0) -> None:
        super().__init__(venv)
        self.weight = float(weight)
        self.tolerance = math.radians(tolerance_deg)
        self.per_cycle = math.radians(turn_per_cycle_deg)
        self._heading = np.full(self.num_envs, np.nan)
        self._position = np.zeros((self.num_envs, 2))

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self._position = np.asarray(obs[:, :2], dtype=np.float64)
        self._heading[:] = np.nan
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        end = np.asarray(obs[:, :2], dtype=np.float64)
        for i in np.flatnonzero(dones):  # the move ended the episode: its end is the terminal obs
            end[i] = infos[i]["terminal_observation"][:2]
        displacement = end - self._position
        moved = np.hypot(displacement[:, 0], displacement[:, 1]) > 1e-4  # a stop is not a heading
        heading = np.arctan2(displacement[:, 1], displacement[:, 0])
        change = np.abs((heading - self._heading + np.pi) % (2 * np.pi) - np.pi)
        charged = moved & np.isfinite(self._heading) & (change > self.tolerance)
        cycles = np.where(charged, np.ceil(np.where(charged, change, 0.0) / self.per_cycle), 0.0)
        rewards = rewards - (self.weight * cycles).astype(rewards.dtype)
        self._heading = np.where(moved, heading, self._heading)
        self._heading[dones] = np.nan
        self._position = np.asarray(obs[:, :2], dtype=np.float64)
        return obs, rewards, dones, infos
