"""The safety filter in the loop of the single env: the same :class:`ControlStack` the batched
env and every fidelity decide with (pocket rule included), one rover at a time."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from marsnav.compose.factory import assemble_stack, build_stack
from marsnav.compose.rover_vec_env import check_filter_matches
from marsnav.env.config import RewardConfig
from marsnav.env.rover_env import MarsRoverEnv
from marsnav.loop.stack import ControlStack
from marsnav.safety.cbf_filter import CBFFilter
from marsnav.system.config import SystemConfig

NO_YAW = np.zeros(1)
"""The holonomic rover's decision reads no heading."""


class SafetyFilterWrapper(gym.Wrapper):
    """Decide every action of a :class:`marsnav.env.MarsRoverEnv` with the F0 control stack of a
    safety filter (:class:`marsnav.safety.CBFFilter`, :func:`marsnav.compose.build_filter`).

    The action stays a direction: :meth:`marsnav.loop.stack.ControlStack.decide` turns it into
    ``w_nom = v·u``, applies the pocket rule (within one step of a guarded circle, unless
    ``pocket_escape`` is False, as ``filter.pocket_escape``) and the filter, and the env moves by
    ``w*`` (the reward pays for the correction). ``info`` gains ``"filter_active"`` (bool:
    ``w* ≠ w_nom``) and ``"correction_norm"`` (m/s), as in
    :class:`marsnav.compose.rover_vec_env.MarsRoverVecEnv`.

    ``stack`` (instead of a filter): decide with that F0 stack (:func:`single_env` passes
    :func:`marsnav.compose.build_stack`'s).

    Raises:
        ValueError: if the filter's ``Δt``, speed or map differ from the env's (the filter's
            guarantee is about the env's step), or a stack with a controller (F1–F3) is given.
    """

    def __init__(self, env: gym.Env, cbf_filter: CBFFilter | None = None, pocket_escape: bool = True, *,
                 stack: ControlStack | None = None) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not hasattr(base, "step_velocity") or not hasattr(base, "config"):
            raise ValueError(f"SafetyFilterWrapper needs a marsnav MarsRoverEnv, got {type(base).__name__}")
        config = base.config
        if (stack is None) == (cbf_filter is None):
            raise ValueError("SafetyFilterWrapper takes a filter or a stack (one of them)")
        if stack is None:
            stack = assemble_stack(config, cbf_filter, None, config.step_length_m if pocket_escape else None)
        if stack.controller is not None or stack.safety_filter is None:
            raise ValueError("SafetyFilterWrapper needs an F0 stack with a filter (no controller)")
        check_filter_matches(stack.safety_filter, config, "cbf_filter")
        if stack.speed_m_s != config.speed_m_s or stack.arrival_half_size_m > config.target_half_size_m:
            raise ValueError("the stack was built for another speed or target; build it from the env's configuration")
        self.cbf_filter = stack.safety_filter
        self.stack = stack

    def step(self, action: ArrayLike):
        base = self.env.unwrapped
        scenario = base.scenario
        if scenario is None:
            raise RuntimeError("call reset() before step()")
        decision = self.stack.decide(np.asarray(action)[None], base.position[None], NO_YAW,
                                     scenario.boulders[None], scenario.target[None])
        w_nom, w_safe = decision.nominal[0], decision.velocity[0]
        obs, reward, terminated, truncated, info = base.step_velocity(w_safe, nominal_velocity=w_nom)
        info: dict[str, Any] = dict(info)
        info["filter_active"] = bool(decision.intervened[0])
        info["correction_norm"] = float(np.hypot(*(w_safe - w_nom)))
        return obs, reward, terminated, truncated, info


def single_env(config: SystemConfig, reward: RewardConfig | None = None,
               render_mode: str | None = None) -> gym.Env:
    """The single env of ``config``: :class:`MarsRoverEnv` on its rules, deciding through
    ``build_stack(config, "F0")`` when it has a filter (the pocket rule as
    ``filter.pocket_escape`` says), exactly as ``MarsRoverVecEnv`` and F0 rollouts decide."""
    env = MarsRoverEnv(render_mode=render_mode, reward=reward, config=config.env)
    stack = build_stack(config, "F0")
    return env if stack.safety_filter is None else SafetyFilterWrapper(env, stack=stack)
