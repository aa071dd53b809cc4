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


def rollout_f0(policy: Policy, scenarios: ScenarioBatch, safety_filter: VelocityFilter | None = None,
               config: EnvConfig = DEFAULT_CONFIG, record_trajectories: bool = False) -> EpisodeBatch:
    """Run one episode per scenario in the assignment's kinematics, all at once.

    Exactly the rules of :class:`~marsnav.env.MarsRoverEnv` (the same :mod:`rules` functions);
    finished rovers leave the batch, so a batch costs as much as its longest episode's live rows.
    """
    n = len(scenarios)
    position = scenarios.rover.copy()
    event = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    interventions = np.zeros(n, dtype=np.int64)
    path = np.zeros(n)
    min_clear = rules.nearest_obstacle(position, scenarios.boulders, config.boulder_radius_m)[0]
    min_seg = min_clear.copy()
    traj = [[p.copy()] for p in position] if record_trajectories else None
    live = np.arange(n)
    while live.size:
        pos, target, boulders = position[live], scenarios.target[live], scenarios.boulders[live]
        obs = rules.observe(pos, target, boulders, config)
        nominal = config.speed_m_s * rules.unit_direction(policy.act(obs), name="policy output")
        velocity = nominal if safety_filter is None else np.asarray(
            safety_filter.filter(pos, boulders, nominal), dtype=np.float64)
        new = rules.advance(pos, velocity, config.dt_s)
        steps[live] += 1
        interventions[live] += np.any(velocity != nominal, axis=-1)
        path[live] += np.hypot(*(new - pos).T)
        clear = rules.nearest_obstacle(new, boulders, config.boulder_radius_m)[0]
        min_clear[live] = np.minimum(min_clear[live], clear)
        seg = rules.segment_clearance(pos, new, boulders, config.boulder_radius_m)
        min_seg[live] = np.minimum(min_seg[live], seg)
        position[live] = new
        if traj is not None:
            for i, p in zip(live.tolist(), new):
                traj[i].append(p.copy())
        outcome = rules.classify(new, target, boulders, steps[live], config)
        event[live] = outcome
        live = live[outcome == Event.NONE]
    return EpisodeBatch(
        event=event, steps=steps, time_s=steps * config.dt_s, min_clearance_m=min_clear,
        min_segment_clearance_m=min_seg, interventions=interventions, path_length_m=path,
        trajectories=[np.asarray(t) for t in traj] if traj is not None else None,
    )
