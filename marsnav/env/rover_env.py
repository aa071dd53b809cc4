"""The assignment's rover environment, one rover at a time (the readable reference)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env import rules
from marsnav.env.config import EnvConfig, RewardConfig
from marsnav.env.observation import ASSIGNMENT_OBSERVATION, layout_name
from marsnav.env.render import MapRenderer
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario, sample_scenario

RESET_OPTIONS = frozenset({"scenario"})
"""The keys ``reset(options=...)`` understands."""


def observation_space(config: EnvConfig, names: tuple[str, ...] = ASSIGNMENT_OBSERVATION) -> gym.spaces.Box:
    """``[x, y, xT, yT, d, dx, dy]`` (and ``cos ψ, sin ψ`` for the heading layout): positions may
    overshoot the map by one step before the episode ends; ``d`` ranges from ``−r`` (on a
    centre) to the map diagonal."""
    layout_name(names)
    reach = config.step_length_m
    lo_pos, hi_pos = -reach, config.map_size_m + reach
    diagonal = float(np.hypot(hi_pos - lo_pos, hi_pos - lo_pos))
    low = [lo_pos, lo_pos, 0, 0, -config.boulder_radius_m, -1, -1]
    high = [hi_pos, hi_pos, config.map_size_m, config.map_size_m, diagonal, 1, 1]
    extra = len(names) - len(ASSIGNMENT_OBSERVATION)
    return gym.spaces.Box(np.array(low + [-1] * extra, dtype=np.float32),
                          np.array(high + [1] * extra, dtype=np.float32), dtype=np.float32)


def action_space(bound: float = 1.0) -> gym.spaces.Box:
    """A 2-vector in ``[-bound, bound]²``; only its direction matters (it is normalised to a unit
    vector), so the box only clips: a policy whose outputs leave it has their directions bent."""
    return gym.spaces.Box(-bound, bound, shape=(2,), dtype=np.float32)


class MarsRoverEnv(gym.Env):
    """A rover on a 25 × 25 m Mars map must reach a 2 × 2 m target without touching six boulders.

    This is the assignment's MDP exactly (docs/ARCHITECTURE.md, "The environment").

    **Observation** ``Box(7,)`` float32: ``[x, y, xT, yT, d, dx, dy]`` — rover centre, target
    centre, distance from the rover centre to the nearest boulder's *edge* and the unit vector
    from the rover centre to that boulder's centre. Metres, map frame (x right, y up, origin at the
    bottom-left corner).

    **Action** ``Box(-1, 1, (2,))``: a direction. The env normalises it to a unit vector ``u``; a
    zero vector means "stay"; a non-finite one raises ``ValueError``.

    **Dynamics** ``x' = x + v·u·Δt`` with ``v = 0.5 m/s`` and ``Δt = 1 s``. With a safety filter
    in the loop (:class:`marsnav.compose.filtered_env.SafetyFilterWrapper`) the env moves by the filtered
    velocity ``w*`` instead (``‖w*‖ ≤ v``) through :meth:`step_velocity`.

    **Reward** (:func:`marsnav.env.rules.reward`): progress towards the target square per full
    step, minus a small cost per step, a bonus on reaching the target, a penalty on a collision
    or on leaving the map, minus a penalty proportional to the safety filter's correction
    (weights: :class:`~marsnav.env.config.RewardConfig`).

    **Start**: rover, target and boulders drawn by :func:`marsnav.env.sample_scenario` from
    ``self.np_random`` (target > 12.5 m from the start, boulders > 6.8 m from everything), or
    given exactly with ``reset(options={"scenario": Scenario(...)})``.

    **End**: after each move, in this precedence — ``collision`` (``‖x − c‖ − 1 < 1`` for a
    boulder), ``out_of_bounds`` (the centre left ``[0, 25]²``), ``reached_target``
    (``max(|x − xT|, |y − yT|) ≤ 1``): terminated; otherwise step 200 is truncated
    (``timeout``). The final step's ``info["event"]`` names the outcome; every ``info`` carries
    ``"scenario"``, ``"steps"`` and ``"event"`` (``"none"`` while running).

    **Arguments**: ``render_mode`` (``"rgb_array"`` or ``"human"``), ``reward`` (a
    :class:`~marsnav.env.config.RewardConfig`), ``config`` (an
    :class:`~marsnav.env.config.EnvConfig`) and/or any of its fields as keywords
    (``num_boulders=8``, ``speed_m_s=0.3``, ...).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, reward: RewardConfig | None = None,
                 config: EnvConfig | None = None, **rules_kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        self.config = (config or EnvConfig()).replace(**rules_kwargs)
        self.reward_config = reward or RewardConfig()
        self.render_mode = render_mode
        self.observation_space = observation_space(self.config)
        self.action_space = action_space()
        self._scenario: Scenario | None = None
        self._position = np.zeros(2)
        self._steps = 0
        self._trail: list[NDArray[np.float64]] = []
        self._renderer = None

    # -- Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"reset(options=...) must be a dict such as {{'scenario': Scenario(...)}} "
                            f"or None, got {type(options).__name__}")
        unknown = sorted(map(str, set(options or {}) - RESET_OPTIONS))
        if unknown:
            raise ValueError(f"reset(options=...) has unknown key(s) {unknown}; the env reads "
                             f"{sorted(RESET_OPTIONS)}")
        super().reset(seed=seed)
        scenario = (options or {}).get("scenario")
        if scenario is None:
            scenario = sample_scenario(self.np_random, self.config)
        elif not isinstance(scenario, Scenario):
            raise TypeError(f"options['scenario'] must be a marsnav.env.Scenario, got {type(scenario).__name__}")
        elif scenario.num_boulders == 0:
            raise ValueError("options['scenario'] needs at least one boulder (the observation "
                             "includes the nearest one)")
        self._scenario = scenario
        self._position = scenario.rover.astype(np.float64).copy()
        self._steps = 0
        self._trail = [self._position.copy()]
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info(Event.NONE)

    def step(self, action: ArrayLike):
        """Move at full speed ``v`` along the normalised ``action``."""
        velocity = self.config.speed_m_s * rules.unit_direction(action)
        return self.step_velocity(velocity)

    def step_velocity(self, velocity: ArrayLike, nominal_velocity: ArrayLike | None = None):
        """Move by a velocity (m/s, shape (2,)) held for ``Δt``; the single place a rover moves.

        ``nominal_velocity`` is what the policy asked for before a safety filter corrected it;
        the reward pays for the correction ``‖velocity − nominal_velocity‖``.
        """
        if self._scenario is None:
            raise RuntimeError("call reset() before step()")
        velocity = np.asarray(velocity, dtype=np.float64)
        if velocity.shape != (2,) or not np.all(np.isfinite(velocity)):
            raise ValueError(f"velocity must be a finite 2-vector, got {velocity!r}")
        nominal = velocity if nominal_velocity is None else np.asarray(nominal_velocity, dtype=np.float64)
        previous = self._position
        self._position = rules.advance(previous, velocity, self.config.dt_s)
        self._steps += 1
        self._trail.append(self._position.copy())
        s = self._scenario
        event = Event(int(rules.classify(self._position, s.target, s.boulders, self._steps, self.config)))
        reward = float(rules.reward(previous, self._position, s.target, event,
                                    np.linalg.norm(velocity - nominal), self.config, self.reward_config))
        terminated = event in (Event.COLLISION, Event.OUT_OF_BOUNDS, Event.REACHED_TARGET)
        truncated = event == Event.TIMEOUT
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, truncated, self._info(event)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = MapRenderer(self.config, human=self.render_mode == "human")
        frame = self._renderer.draw(self._scenario, np.asarray(self._trail), steps=self._steps)
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers -------------------------------------------------------------------------------
    @property
    def position(self) -> NDArray[np.float64]:
        """The rover centre (m), a copy."""
        return self._position.copy()

    @property
    def scenario(self) -> Scenario | None:
        return self._scenario

    def _observation(self) -> NDArray[np.float32]:
        s = self._scenario
        return rules.observe(self._position, s.target, s.boulders, self.config)

    def _info(self, event: Event) -> dict[str, Any]:
        return {"scenario": self._scenario, "steps": self._steps, "event": event.label}
