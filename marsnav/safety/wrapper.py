"""The safety filter in the loop of the single env (the readable twin of the batched env's
``safety_filter=`` argument)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from marsnav.env import rules
from marsnav.interfaces import VelocityFilter


class SafetyFilterWrapper(gym.Wrapper):
    """Filter every action of a :class:`marsnav.env.MarsRoverEnv` through a safety filter
    (:class:`marsnav.safety.CBFFilter`).

    The action stays a direction: ``u = unit_direction(action)``, ``w_nom = v·u``, then
    ``w* = cbf_filter.filter(position, boulders, w_nom)`` and the env moves by ``w*`` (the reward
    pays for the correction). ``info`` gains ``"filter_active"`` (bool: ``w* ≠ w_nom``) and
    ``"correction_norm"`` (m/s), computed as in :class:`marsnav.env.MarsRoverVecEnv`.

    Raises:
        ValueError: if the filter's ``Δt``, speed or map differ from the env's (the filter's
            guarantee is about the env's step).
    """

    def __init__(self, env: gym.Env, cbf_filter: VelocityFilter) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not hasattr(base, "step_velocity") or not hasattr(base, "config"):
            raise ValueError(f"SafetyFilterWrapper needs a marsnav MarsRoverEnv, got {type(base).__name__}")
        config = base.config
        for name in ("dt_s", "speed_m_s", "map_size_m"):
            mine, theirs = getattr(cbf_filter, name), getattr(config, name)
            if mine != theirs:
                raise ValueError(f"cbf_filter.{name}={mine} but the env has {name}={theirs}; build "
                                 "the filter from the same configuration (marsnav.system.build_filter)")
        self.cbf_filter = cbf_filter

    def step(self, action: ArrayLike):
        base = self.env.unwrapped
        if base.scenario is None:
            raise RuntimeError("call reset() before step()")
        w_nom = base.config.speed_m_s * rules.unit_direction(action)
        w_safe = np.asarray(self.cbf_filter.filter(base.position, base.scenario.boulders, w_nom),
                            dtype=np.float64)
        obs, reward, terminated, truncated, info = base.step_velocity(w_safe, nominal_velocity=w_nom)
        info: dict[str, Any] = dict(info)
        info["filter_active"] = bool(np.any(w_safe != w_nom))
        info["correction_norm"] = float(np.hypot(*(w_safe - w_nom)))
        return obs, reward, terminated, truncated, info
