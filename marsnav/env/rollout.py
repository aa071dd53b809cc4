"""Batched episodes at fidelity F0 (the assignment's kinematics), and the result format every
fidelity shares (F0 here, F1 in :mod:`marsnav.controllers`, F2 in :mod:`marsnav.sim`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env import rules
from marsnav.env.config import DEFAULT_CONFIG, EnvConfig
from marsnav.env.interfaces import Policy, VelocityFilter
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch


@dataclass
class EpisodeBatch:
    """What happened in ``n`` episodes, one row each (same row order as the scenarios)."""

    event: NDArray[np.int64]
    """:class:`~marsnav.env.rules.Event` code of the outcome."""
    steps: NDArray[np.int64]
    """Control cycles until the end (each lasts ``dt_s``)."""
    time_s: NDArray[np.float64]
    """Episode duration in seconds."""
    min_clearance_m: NDArray[np.float64]
    """Smallest distance from the reference point to a boulder edge over the 1 Hz samples."""
    min_segment_clearance_m: NDArray[np.float64]
    """Smallest distance to a boulder edge along the straight segments between samples."""
    interventions: NDArray[np.int64]
    """Cycles in which the safety filter changed the policy's velocity."""
    path_length_m: NDArray[np.float64]
    """Distance travelled by the reference point."""
    trajectories: list[NDArray[np.float64]] | None = None
    """Optional per-episode positions, shape ``(steps + 1, 2)`` each."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Fidelity-specific per-episode arrays (e.g. physical contacts in F2)."""

    def __len__(self) -> int:
        return int(self.event.shape[0])

    def counts(self) -> dict[str, int]:
        """Episodes per outcome label (``reached_target``, ``collision``, ...)."""
        return {e.label: int(np.sum(self.event == e)) for e in Event if e != Event.NONE}


class EpisodeTracker:
    """Per-episode bookkeeping of a batched rollout, shared by F0 (:func:`rollout_f0`) and F1
    (:func:`marsnav.controllers.rollout_f1`): the live rows, steps, interventions, path length,
    sample and segment clearances, trajectories and the outcome by :func:`rules.classify`.

    A rollout calls :meth:`observe` for the live rows, decides where they move, then
    :meth:`step`; finished rovers leave the batch.
    """

    def __init__(self, scenarios: ScenarioBatch, config: EnvConfig, record_trajectories: bool) -> None:
        n = len(scenarios)
        self.scenarios, self.config = scenarios, config
        self.position = scenarios.rover.copy()
        self.event = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.interventions = np.zeros(n, dtype=np.int64)
        self.path = np.zeros(n)
        # The nearest boulder of every current position: the clearance record and the next
        # observation both need it, so it is computed once per step.
        self._distance, self._direction = rules.nearest_obstacle(
            self.position, scenarios.boulders, config.boulder_radius_m)
        self.min_clear = self._distance.copy()
        self.min_seg = self._distance.copy()
        self.trajectories = [[p.copy()] for p in self.position] if record_trajectories else None
        self.live = np.arange(n)

    def observe(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float32]]:
        """``(position, target, boulders, obs)`` of the live rows."""
        live = self.live
        position, target = self.position[live], self.scenarios.target[live]
        obs = rules.observation(position, target, self._distance[live], self._direction[live])
        return position, target, self.scenarios.boulders[live], obs

    def step(self, new_position: NDArray[np.float64], intervened: NDArray[np.bool_]) -> None:
        """The live rows moved to ``new_position`` (a turn in place keeps it); record and judge."""
        live, config = self.live, self.config
        old, target, boulders = self.position[live], self.scenarios.target[live], self.scenarios.boulders[live]
        self.steps[live] += 1
        self.interventions[live] += intervened
        self.path[live] += np.hypot(*(new_position - old).T)
        distance, direction = rules.nearest_obstacle(new_position, boulders, config.boulder_radius_m)
        self._distance[live], self._direction[live] = distance, direction
        self.min_clear[live] = np.minimum(self.min_clear[live], distance)
        segment = rules.segment_clearance(old, new_position, boulders, config.boulder_radius_m)
        self.min_seg[live] = np.minimum(self.min_seg[live], segment)
        self.position[live] = new_position
        if self.trajectories is not None:
            for i, p in zip(live.tolist(), new_position):
                self.trajectories[i].append(p.copy())
        outcome = rules.classify(new_position, target, boulders, self.steps[live], config)
        self.event[live] = outcome
        self.live = live[outcome == Event.NONE]

    def result(self, extra: dict[str, Any] | None = None) -> EpisodeBatch:
        return EpisodeBatch(
            event=self.event, steps=self.steps, time_s=self.steps * self.config.dt_s,
            min_clearance_m=self.min_clear, min_segment_clearance_m=self.min_seg,
            interventions=self.interventions, path_length_m=self.path,
            trajectories=None if self.trajectories is None else [np.asarray(t) for t in self.trajectories],
            extra=extra or {},
        )


def rollout_f0(policy: Policy, scenarios: ScenarioBatch, safety_filter: VelocityFilter | None = None,
               config: EnvConfig = DEFAULT_CONFIG, record_trajectories: bool = False) -> EpisodeBatch:
    """Run one episode per scenario in the assignment's kinematics, all at once.

    Exactly the rules of :class:`~marsnav.env.MarsRoverEnv` (the same :mod:`rules` functions);
    finished rovers leave the batch, so a batch costs as much as its longest episode's live rows.
    """
    tracker = EpisodeTracker(scenarios, config, record_trajectories)
    while tracker.live.size:
        pos, _, boulders, obs = tracker.observe()
        nominal = config.speed_m_s * rules.unit_direction(policy.act(obs), name="policy output")
        velocity = nominal if safety_filter is None else np.asarray(
            safety_filter.filter(pos, boulders, nominal), dtype=np.float64)
        tracker.step(rules.advance(pos, velocity, config.dt_s), np.any(velocity != nominal, axis=-1))
    return tracker.result()
