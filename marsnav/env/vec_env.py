"""All rovers stepped at once in numpy: the batched env behind training and campaigns."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from marsnav.env import rules
from marsnav.env.config import EnvConfig, RewardConfig
from marsnav.env.interfaces import VelocityFilter
from marsnav.env.rover_env import action_space, observation_space
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario, ScenarioBatch, sample_scenarios

_TERMINAL = (Event.COLLISION, Event.OUT_OF_BOUNDS, Event.REACHED_TARGET)



class MarsRoverVecEnv(VecEnv):
    """``num_envs`` copies of :class:`~marsnav.env.MarsRoverEnv` stepped at once in numpy.

    The rules are exactly the single env's (:mod:`marsnav.env.rules`): the same scenario and the
    same actions give the same trajectory, rewards and events. It is a Stable-Baselines3
    ``VecEnv``: a finished sub-env is reset at once to a fresh scenario, its last observation is
    in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` is set on
    timeouts; ``infos[i]["event"]`` and ``infos[i]["scenario"]`` describe the finished episode.

    Args:
        num_envs: number of rovers ``N``.
        seed: seeds the stream of scenarios drawn at reset and auto-reset.
        safety_filter: optional filter with ``.filter(position (N, 2), boulders (N, k, 2),
            w_nom (N, 2)) -> w* (N, 2)``. The rover then moves by ``w*`` and every step's
            ``infos[i]`` carries ``"filter_active"`` and ``"correction_norm"`` (m/s).
        reward: reward weights (:class:`~marsnav.env.config.RewardConfig`).
        config: the rules (:class:`~marsnav.env.config.EnvConfig`); any of its fields may also be
            passed as keywords.
    """

    def __init__(self, num_envs: int, seed: int | None = None, safety_filter: VelocityFilter | None = None,
                 reward: RewardConfig | None = None, config: EnvConfig | None = None,
                 render_mode: str | None = None, **rules_kwargs: Any) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.config = (config or EnvConfig()).replace(**rules_kwargs)
        if self.config.num_boulders < 1:
            raise ValueError("MarsRoverVecEnv needs num_boulders >= 1 (the observation includes the nearest one)")
        self.reward_config = reward or RewardConfig()
        # A filter built for another step, speed or map proves nothing about this env.
        for name in ("dt_s", "speed_m_s", "map_size_m"):
            mine = getattr(self.config, name)
            if safety_filter is not None and getattr(safety_filter, name, mine) != mine:
                raise ValueError(f"safety_filter.{name}={getattr(safety_filter, name)} differs from the "
                                 f"env's {name}={mine}; build it with CBFFilter.from_env_config(config)")
        self.safety_filter = safety_filter
        self.render_mode = render_mode
        super().__init__(num_envs, observation_space(self.config), action_space())
        self._rng = np.random.default_rng(seed)
        self._reservoir: ScenarioBatch | None = None
        self._reservoir_next = 0
        k = self.config.num_boulders
        self.position = np.zeros((num_envs, 2))
        self.target = np.zeros((num_envs, 2))
        self.boulders = np.zeros((num_envs, k, 2))
        self.start = np.zeros((num_envs, 2))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self._actions: NDArray[np.float64] | None = None

    # -- scenarios ----------------------------------------------------------------------------
    def _load(self, rows: NDArray[np.int64] | slice, batch: ScenarioBatch) -> None:
        self.position[rows] = batch.rover
        self.start[rows] = batch.rover
        self.target[rows] = batch.target
        self.boulders[rows] = batch.boulders
        self.steps[rows] = 0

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
        return Scenario._trusted(self.start[index], self.target[index], self.boulders[index])

    def reset(self) -> NDArray[np.float32]:
        seeds = [s for s in self._seeds if s is not None]
        if seeds:
            self._rng = np.random.default_rng(seeds[0])
            self._reservoir = None
        self._reset_seeds()
        self._reset_options()
        self._load(slice(None), self._draw(self.num_envs))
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
        self._load(slice(None), batch)
        return self.observe()

    def observe(self) -> NDArray[np.float32]:
        """The current observations, shape ``(N, 7)``."""
        return rules.observe(self.position, self.target, self.boulders, self.config)

    # -- stepping -----------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {actions.shape}")
        self._actions = actions

    def nominal_velocity(self, actions: ArrayLike) -> NDArray[np.float64]:
        """Full-speed velocity along each normalised action (m/s), shape ``(N, 2)``."""
        return self.config.speed_m_s * rules.unit_direction(actions, name="actions")

    def safe_velocity(self, nominal: NDArray[np.float64]) -> NDArray[np.float64]:
        """The velocity the rovers will move by: the filter's output, or ``nominal`` without one."""
        if self.safety_filter is None:
            return nominal
        return np.asarray(self.safety_filter.filter(self.position, self.boulders, nominal), dtype=np.float64)

    def move(self, velocity: NDArray[np.float64], nominal: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Move every rover by ``velocity`` for one ``Δt``: the batched twin of
        :meth:`MarsRoverEnv.step_velocity`. Returns ``(rewards, events)``; does not reset."""
        previous = self.position
        self.position = rules.advance(previous, velocity, self.config.dt_s)
        self.steps += 1
        events = rules.classify(self.position, self.target, self.boulders, self.steps, self.config)
        correction = np.hypot(*(velocity - nominal).T)
        rewards = rules.reward(previous, self.position, self.target, events, correction,
                               self.config, self.reward_config)
        return rewards, events

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        nominal = self.nominal_velocity(self._actions)
        self._actions = None
        velocity = self.safe_velocity(nominal)
        rewards, events = self.move(velocity, nominal)
        obs = self.observe()
        dones = events != Event.NONE
        if self.safety_filter is None:
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        else:
            correction = np.hypot(*(velocity - nominal).T)
            active = np.any(velocity != nominal, axis=-1)
            infos = [{"filter_active": a, "correction_norm": c}
                     for a, c in zip(active.tolist(), correction.tolist())]
        done_rows = np.flatnonzero(dones)
        if done_rows.size:
            for i in done_rows.tolist():
                event = Event(int(events[i]))
                infos[i].update(terminal_observation=obs[i].copy(), event=event.label,
                                steps=int(self.steps[i]), scenario=self.scenario(i))
                infos[i]["TimeLimit.truncated"] = event == Event.TIMEOUT
            self._load(done_rows, self._draw(done_rows.size))
            obs[done_rows] = rules.observe(self.position[done_rows], self.target[done_rows],
                                           self.boulders[done_rows], self.config)
        return obs, rewards.astype(np.float32), dones, infos

    # -- the rest of the VecEnv API -----------------------------------------------------------
    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"MarsRoverVecEnv has no per-env method {method_name!r}; its rovers "
                             "are rows of arrays, not env objects")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        from marsnav.env.render import MapRenderer

        renderer = MapRenderer(self.config)
        try:
            return [renderer.draw(self.scenario(i), np.stack([self.start[i], self.position[i]]),
                                  steps=int(self.steps[i])) for i in range(self.num_envs)]
        finally:
            renderer.close()
