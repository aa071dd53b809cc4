"""All rovers stepped at once in numpy: the batched single env (F0), an SB3 ``VecEnv``."""

from __future__ import annotations

from typing import Any

from marsnav.compose.factory import assemble_stack
from marsnav.env.config import EnvConfig, RewardConfig
from marsnav.env.observation import ASSIGNMENT_OBSERVATION
from marsnav.env.rover_env import action_space, observation_space
from marsnav.loop.plants import HolonomicPlant
from marsnav.loop.vec_env import ClosedLoopVecEnv, check_num_envs
from marsnav.safety.cbf_filter import CBFFilter


def check_filter_matches(safety_filter: CBFFilter | None, rules: EnvConfig, owner: str) -> None:
    """A filter built for another step, speed or map proves nothing about this env: refuse it."""
    for name in ("dt_s", "speed_m_s", "map_size_m"):
        mine = getattr(rules, name)
        if safety_filter is not None and getattr(safety_filter, name, mine) != mine:
            raise ValueError(f"{owner}.{name}={getattr(safety_filter, name)} differs from the "
                             f"env's {name}={mine}; build both from one configuration "
                             "(marsnav.compose.build_filter)")


class MarsRoverVecEnv(ClosedLoopVecEnv):
    """``num_envs`` copies of :class:`~marsnav.env.MarsRoverEnv` (with the filter: of
    :class:`~marsnav.compose.filtered_env.SafetyFilterWrapper`) stepped at once in numpy.

    The rules are exactly the single env's (:mod:`marsnav.env.rules`): the same scenario and the
    same actions give the same trajectory, rewards and events. It is the closed loop
    (:class:`~marsnav.loop.vec_env.ClosedLoopVecEnv`) on the F0 plant: an SB3 ``VecEnv`` whose
    finished sub-envs reset at once to a fresh scenario, with the last observation in
    ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` set on timeouts;
    ``infos[i]["event"]`` and ``infos[i]["scenario"]`` describe the finished episode.

    Args:
        num_envs: number of rovers ``N``.
        seed: seeds the stream of scenarios drawn at reset and auto-reset.
        safety_filter: optional filter (:func:`marsnav.compose.build_filter`). The rover then
            moves by ``w*`` of the stack :func:`~marsnav.compose.assemble_stack` builds with it
            (the pocket rule within one step of a guarded circle unless ``pocket_escape`` is
            False, as ``filter.pocket_escape``) and every step's ``infos[i]`` carries
            ``"filter_active"`` and ``"correction_norm"`` (m/s).
        reward: reward weights (:class:`~marsnav.env.config.RewardConfig`).
        config: the rules (:class:`~marsnav.env.config.EnvConfig`); any of its fields may also be
            passed as keywords.
    """

    def __init__(self, num_envs: int, seed: int | None = None, safety_filter: CBFFilter | None = None,
                 reward: RewardConfig | None = None, config: EnvConfig | None = None,
                 render_mode: str | None = None, pocket_escape: bool = True, **rules_kwargs: Any) -> None:
        rules = (config or EnvConfig()).replace(**rules_kwargs)
        check_filter_matches(safety_filter, rules, "safety_filter")
        stack = assemble_stack(rules, safety_filter, None, rules.step_length_m if pocket_escape else None)
        super().__init__(check_num_envs(num_envs), HolonomicPlant(num_envs, rules.dt_s), stack, rules,
                         ASSIGNMENT_OBSERVATION, observation_space(rules), action_space(),
                         seed=seed, reward_config=reward, render_mode=render_mode)
