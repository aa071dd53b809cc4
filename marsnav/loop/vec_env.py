"""The closed loop as a Stable-Baselines3 ``VecEnv``: what training and the batched env step.

:class:`ClosedLoopVecEnv` runs ``num_envs`` rovers of one plant through the very cycle of
:func:`marsnav.loop.closed_loop.cycle`: the actions are the policy's outputs, the stack filters
and executes them, the tracker judges the new poses, and the reward is
:func:`marsnav.env.rules.reward` per control cycle (a turning cycle earns no progress and pays the
step penalty, so a policy trained on the F1 plant learns what turning costs). A finished rover
starts the next scenario of its seeded stream at once, as SB3 expects of a ``VecEnv``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from marsnav.env.config import EnvConfig, RewardConfig
from marsnav.env.render import MapRenderer
from marsnav.env.rules import Event, reward
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenarios
from marsnav.interfaces import Plant
from marsnav.loop.closed_loop import cycle, initial_yaw, observe
from marsnav.loop.stack import ControlStack
from marsnav.loop.tracker import EpisodeTracker


def check_num_envs(num_envs: object) -> int:
    """``num_envs`` if it is a positive integer; ``ValueError`` otherwise."""
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    return num_envs


class _Names:
    """Stands in for the policy when building observations: only the layout matters."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.observation_names = names


class ClosedLoopVecEnv(VecEnv):
    """``num_envs`` rovers of ``plant`` driven by ``stack``, one control cycle per step.

    Args:
        num_envs: rovers ``N``.
        plant: the plant (one slot per rover).
        stack: the decision of each cycle (filter, and the controller for F1–F3 plants).
        rules: the env's rules, ``max_steps`` being the time limit in cycles.
        observation_names: the observation layout (:mod:`marsnav.env.observation`).
        observation_space: its ``Box``.
        action_space: the action ``Box`` (a direction).
        seed: seeds the stream of scenarios drawn at reset and auto-reset.
        reward: reward weights.
        initial_yaw_rad: the heading each episode starts with (the SDF world spawns facing +x).

    ``infos[i]`` carries ``filter_active`` and ``correction_norm`` (m/s) when a filter is in the
    loop; for a finished episode also ``terminal_observation``, ``event``, ``steps``,
    ``scenario`` and ``TimeLimit.truncated`` (timeouts).
    """

    def __init__(self, num_envs: int, plant: Plant, stack: ControlStack, rules: EnvConfig,
                 observation_names: tuple[str, ...], observation_space: spaces.Box,
                 action_space: spaces.Box, seed: int | None = None, reward_config: RewardConfig | None = None,
                 initial_yaw_rad: float = 0.0, render_mode: str | None = None) -> None:
        check_num_envs(num_envs)
        if rules.num_boulders < 1:
            raise ValueError("the closed loop needs num_boulders >= 1 (the observation includes the nearest one)")
        self.config = rules
        self.reward_config = reward_config or RewardConfig()
        self.plant, self.stack = plant, stack
        self.safety_filter = stack.safety_filter
        self.render_mode = render_mode
        self._layout = _Names(observation_names)
        self._yaw0 = float(initial_yaw_rad)
        super().__init__(num_envs, observation_space, action_space)
        self._rng = np.random.default_rng(seed)
        self._reservoir: ScenarioBatch | None = None
        self._reservoir_next = 0
        self.tracker = EpisodeTracker(num_envs, rules, judge_footprint=False)  # training reports no batch
        self.start = np.zeros((num_envs, 2))
        self._all = np.arange(num_envs, dtype=np.intp)
        self._actions: NDArray[np.float64] | None = None

    # -- scenarios ----------------------------------------------------------------------------
    def _load(self, rows: NDArray[np.intp], batch: ScenarioBatch) -> None:
        self.plant.reset(rows, batch, initial_yaw(self._yaw0, len(rows)))
        self.tracker.start(rows, batch, *self.plant.pose(rows))
        self.start[rows] = batch.rover

    def _draw(self, n: int) -> ScenarioBatch:
        """The next ``n`` scenarios of this env's seeded stream.

        Drawn in blocks: batched rejection sampling costs the same for 1 or 1,000 scenarios, and
        a few rovers finish on most steps."""
        block = max(1024, self.num_envs)
        parts = []
        while n > 0:
            if self._reservoir is None or self._reservoir_next == len(self._reservoir):
                self._reservoir = sample_scenarios(self._rng, block, self.config)
                self._reservoir_next = 0
            take = min(n, len(self._reservoir) - self._reservoir_next)
            sl = slice(self._reservoir_next, self._reservoir_next + take)
            parts.append(ScenarioBatch(self._reservoir.rover[sl], self._reservoir.target[sl],
                                       self._reservoir.boulders[sl]))
            self._reservoir_next += take
            n -= take
        return parts[0] if len(parts) == 1 else ScenarioBatch.concatenate(parts)

    def scenario(self, index: int) -> Scenario:
        """The scenario sub-env ``index`` is running."""
        t = self.tracker
        return Scenario._trusted(self.start[index], t.target[index], t.boulders[index])

    def reset(self) -> NDArray[np.float32]:
        seeds = [s for s in self._seeds if s is not None]
        if seeds:
            self._rng = np.random.default_rng(seeds[0])
            self._reservoir = None
        self._reset_seeds()
        self._reset_options()
        self._load(self._all, self._draw(self.num_envs))
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self.observe()

    def reset_to(self, scenarios: Sequence[Scenario] | ScenarioBatch) -> NDArray[np.float32]:
        """Start every sub-env from the given scenarios (``num_envs`` of them); returns obs."""
        batch = scenarios if isinstance(scenarios, ScenarioBatch) else ScenarioBatch.stack(list(scenarios))
        if len(batch) != self.num_envs:
            raise ValueError(f"reset_to needs {self.num_envs} scenarios (one per sub-env), got {len(batch)}")
        if batch.boulders.shape[1] != self.config.num_boulders:
            raise ValueError(f"scenarios have {batch.boulders.shape[1]} boulders but this env has "
                             f"num_boulders={self.config.num_boulders}")
        self._load(self._all, batch)
        return self.observe()

    def observe(self, rows: NDArray[np.intp] | None = None) -> NDArray[np.float32]:
        """The current observations of ``rows`` (default all), ``(n, len(observation_names))``."""
        return observe(self.tracker, self.plant, self._layout, self._all if rows is None else rows)[2]

    # -- stepping -----------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            raise ValueError(f"actions must be finite, got {actions!r}")
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        actions, self._actions = self._actions, None
        rows = self._all
        previous, yaw = self.plant.pose(rows)
        decision, events = cycle(self.tracker, self.plant, self.stack, rows, actions, previous, yaw)
        velocity, nominal = decision.velocity, decision.nominal
        correction = np.hypot(*(velocity - nominal).T)
        rewards = reward(previous, self.tracker.position, self.tracker.target, events, correction,
                         self.config, self.reward_config)
        obs = self.observe()
        dones = events != Event.NONE
        if self.safety_filter is None:
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        else:
            infos = [{"filter_active": a, "correction_norm": c}
                     for a, c in zip(decision.intervened.tolist(), correction.tolist())]
        done_rows = np.flatnonzero(dones).astype(np.intp)
        if done_rows.size:
            for i in done_rows.tolist():
                event = Event(int(events[i]))
                infos[i].update(terminal_observation=obs[i].copy(), event=event.label,
                                steps=int(self.tracker.steps[i]), scenario=self.scenario(i))
                infos[i]["TimeLimit.truncated"] = event == Event.TIMEOUT
            self._load(done_rows, self._draw(done_rows.size))
            obs[done_rows] = self.observe(done_rows)
        return obs, rewards.astype(np.float32), dones, infos

    # -- the rest of the VecEnv API -----------------------------------------------------------
    def close(self) -> None:
        self.plant.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"{type(self).__name__} has no per-env method {method_name!r}; its rovers "
                             "are rows of arrays, not env objects")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        renderer = MapRenderer(self.config)
        try:
            position = self.tracker.position
            return [renderer.draw(self.scenario(i), np.stack([self.start[i], position[i]]),
                                  steps=int(self.tracker.steps[i])) for i in range(self.num_envs)]
        finally:
            renderer.close()
