"""Episode bookkeeping shared by every fidelity: outcomes, clearances, path length, interventions.

:class:`EpisodeTracker` follows a batch of rovers through their episodes: after every control
cycle it records the new pose, judges it with :func:`marsnav.env.rules.classify` (collision,
out of bounds, reached target, timeout, in that precedence) and keeps the smallest clearance at
the samples and along the path between them. :class:`EpisodeBatch` is what it reports, the same
for F0 (assignment kinematics), F1 (unicycle), F2 (physics) and F3 (the ROS graph).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env import rules
from marsnav.env.config import EnvConfig
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, FloatArray, Rows


@dataclass
class EpisodeBatch:
    """What happened in ``n`` episodes, one row each (same row order as the scenarios)."""

    event: NDArray[np.int64]
    """:class:`~marsnav.env.rules.Event` code of the outcome."""
    steps: NDArray[np.int64]
    """Control cycles until the end (each lasts ``dt_s``), turning ones included."""
    time_s: NDArray[np.float64]
    """Episode duration in seconds."""
    min_clearance_m: NDArray[np.float64]
    """Smallest distance from the reference point to a boulder edge over the 1 Hz samples."""
    min_segment_clearance_m: NDArray[np.float64]
    """Smallest distance to a boulder edge along the path between samples (the straight chord,
    or the physics trace where the plant records one)."""
    interventions: NDArray[np.int64]
    """Cycles in which the safety filter changed the policy's velocity."""
    path_length_m: NDArray[np.float64]
    """Distance travelled by the reference point."""
    trajectories: list[NDArray[np.float64]] | None = None
    """Optional per-episode positions, shape ``(steps + 1, 2)`` each."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Fidelity-specific per-episode results: ``turn_cycles``, ``drive_cycles``,
    ``final_yaw_rad``, ``final_position_m`` (F1–F3), ``yaw_trajectories`` (when recorded),
    ``contacts`` and the like (F2, from the plant)."""

    def __len__(self) -> int:
        return int(self.event.shape[0])

    def counts(self) -> dict[str, int]:
        """Episodes per outcome label (``reached_target``, ``collision``, ...)."""
        return {e.label: int(np.sum(self.event == e)) for e in Event if e != Event.NONE}


class EpisodeTracker:
    """Per-episode state of ``n`` rover slots.

    :meth:`start` begins episodes in some slots; :meth:`step` records one control cycle of the
    live slots and returns their outcome codes. ``live`` holds the slots whose episode runs. The
    nearest boulder of every current position is computed once per cycle and kept for the next
    observation (:meth:`nearest`).

    Args:
        n: number of slots.
        config: the rules; ``config.max_steps`` is the fidelity's time limit in cycles.
        record_trajectories: keep every sample's position and yaw.
    """

    def __init__(self, n: int, config: EnvConfig, record_trajectories: bool = False) -> None:
        self.config = config
        self.record = record_trajectories
        k = config.num_boulders
        self.target = np.zeros((n, 2))
        self.boulders = np.zeros((n, k, 2))
        self.position = np.zeros((n, 2))
        self.yaw = np.zeros(n)
        self.event = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.interventions = np.zeros(n, dtype=np.int64)
        self.path = np.zeros(n)
        self.turn_cycles = np.zeros(n, dtype=np.int64)
        self.drive_cycles = np.zeros(n, dtype=np.int64)
        self.min_clear = np.zeros(n)
        self.min_seg = np.zeros(n)
        self._distance = np.zeros(n)
        self._direction = np.zeros((n, 2))
        # Every sample, as (rows, positions, yaws) per cycle: vectorised appends; an episode's
        # path is gathered only when asked for (trajectories()).
        self._samples: list[tuple[Rows, FloatArray, FloatArray]] = []
        self._episode_start = np.zeros(n, dtype=np.int64)
        self._running = np.zeros(n, dtype=bool)

    def start(self, rows: Rows, scenarios: ScenarioBatch, position: FloatArray, yaw: FloatArray) -> None:
        """Begin the episodes of ``scenarios`` in slots ``rows``, the rovers at ``position``."""
        k = scenarios.boulders.shape[1]
        if k != self.boulders.shape[1]:
            # The scenarios say how many boulders there are (a world file may hold any number,
            # not only the rules' num_boulders); the episodes running together must agree.
            if self._running.any():
                raise ValueError(f"scenarios have {k} boulders but the running episodes have "
                                 f"{self.boulders.shape[1]}")
            self.boulders = np.zeros((len(self.event), k, 2))
        self.target[rows] = scenarios.target
        self.boulders[rows] = scenarios.boulders
        self.position[rows] = position
        self.yaw[rows] = yaw
        for name in ("event", "steps", "interventions", "turn_cycles", "drive_cycles"):
            getattr(self, name)[rows] = 0
        self.path[rows] = 0.0
        distance, direction = rules.nearest_obstacle(position, scenarios.boulders, self.config.boulder_radius_m)
        self._distance[rows], self._direction[rows] = distance, direction
        self.min_clear[rows] = distance
        self.min_seg[rows] = distance
        if self.record:
            self._episode_start[rows] = len(self._samples)
            self._samples.append((np.array(rows, dtype=np.intp), np.array(position, dtype=np.float64),
                                  np.array(yaw, dtype=np.float64)))
        self._running[rows] = True

    @property
    def live(self) -> Rows:
        """The slots whose episode runs, in increasing order."""
        return np.flatnonzero(self._running)

    def nearest(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        """``(distance to the nearest boulder edge (n,), unit direction to its centre (n, 2))``."""
        return self._distance[rows], self._direction[rows]

    def step(self, rows: Rows, new_position: FloatArray, new_yaw: FloatArray, command: Command,
             intervened: NDArray[np.bool_] | None, trace: list[FloatArray] | None = None
             ) -> NDArray[np.int64]:
        """Record one cycle of slots ``rows`` (a turn in place keeps the position); returns their
        outcome codes. Finished slots leave ``live``.

        ``intervened``: where the filter changed the velocity (None when unknown, e.g. a twist
        received over ROS). ``trace``: the plant's path between the samples (None: the chord).
        """
        config = self.config
        old, boulders = self.position[rows], self.boulders[rows]
        self.steps[rows] += 1
        if intervened is not None:
            self.interventions[rows] += intervened
        if command.linear_m_s is not None:
            self.turn_cycles[rows] += command.angular_rad_s != 0.0
            self.drive_cycles[rows] += command.linear_m_s != 0.0
        distance, direction = rules.nearest_obstacle(new_position, boulders, config.boulder_radius_m)
        self._distance[rows], self._direction[rows] = distance, direction
        self.min_clear[rows] = np.minimum(self.min_clear[rows], distance)
        if trace is None:
            self.path[rows] += np.hypot(*(new_position - old).T)
            segment = rules.segment_clearance(old, new_position, boulders, config.boulder_radius_m)
        else:
            length, segment = _trace_measures(trace, boulders, config.boulder_radius_m)
            self.path[rows] += length
        self.min_seg[rows] = np.minimum(self.min_seg[rows], segment)
        self.position[rows] = new_position
        self.yaw[rows] = new_yaw
        if self.record:
            self._samples.append((np.array(rows, dtype=np.intp), np.array(new_position, dtype=np.float64),
                                  np.array(new_yaw, dtype=np.float64)))
        outcome = rules.classify(new_position, self.target[rows], boulders, self.steps[rows], config)
        self.event[rows] = outcome
        self._running[np.asarray(rows)[outcome != Event.NONE]] = False
        return outcome

    def trajectories(self, rows: Rows) -> tuple[list[FloatArray], list[FloatArray]]:
        """The recorded positions ``(steps + 1, 2)`` and yaws ``(steps + 1,)`` of the current
        episode of each of ``rows`` (needs ``record_trajectories``)."""
        if not self.record:
            raise ValueError("trajectories were not recorded; pass record_trajectories=True")
        rows = np.asarray(rows, dtype=np.intp)
        if not self._samples or rows.size == 0:
            return [np.zeros((0, 2)) for _ in rows], [np.zeros(0) for _ in rows]
        first = int(np.min(self._episode_start[rows]))
        recent = self._samples[first:]
        sample_rows = np.concatenate([r for r, _, _ in recent])
        cycle = np.concatenate([np.full(len(r), first + k) for k, (r, _, _) in enumerate(recent)])
        keep = cycle >= self._episode_start[sample_rows]  # this episode's samples, not a previous one's
        order = np.flatnonzero(keep)[np.argsort(sample_rows[keep], kind="stable")]
        sorted_rows = sample_rows[order]
        sample_pos = np.concatenate([p for _, p, _ in recent])[order]
        sample_yaw = np.concatenate([y for _, _, y in recent])[order]
        lo = np.searchsorted(sorted_rows, rows, side="left")
        hi = np.searchsorted(sorted_rows, rows, side="right")
        return ([sample_pos[a:b] for a, b in zip(lo, hi)], [sample_yaw[a:b] for a, b in zip(lo, hi)])

    def result(self, rows: Rows | None = None, twist: bool = True,
               extra: dict[str, Any] | None = None) -> EpisodeBatch:
        """The episodes of ``rows`` (default: every slot). ``twist``: the plant took twist
        commands, so the turn and drive counts and the final heading mean something."""
        rows = np.arange(len(self.event)) if rows is None else np.asarray(rows)
        positions, yaws = self.trajectories(rows) if self.record else (None, None)
        extras: dict[str, Any] = {}
        if twist:
            extras.update(turn_cycles=self.turn_cycles[rows], drive_cycles=self.drive_cycles[rows],
                          final_yaw_rad=self.yaw[rows], final_position_m=self.position[rows])
            if yaws is not None:
                extras["yaw_trajectories"] = yaws
        extras.update(extra or {})
        return EpisodeBatch(
            event=self.event[rows], steps=self.steps[rows], time_s=self.steps[rows] * self.config.dt_s,
            min_clearance_m=self.min_clear[rows], min_segment_clearance_m=self.min_seg[rows],
            interventions=self.interventions[rows], path_length_m=self.path[rows],
            trajectories=positions,
            extra=extras,
        )


def _trace_measures(trace: list[FloatArray], boulders: FloatArray, boulder_radius_m: float
                    ) -> tuple[FloatArray, FloatArray]:
    """Path length and smallest segment clearance of each row's trace ``(m_i, 2)``."""
    length = np.zeros(len(trace))
    clearance = np.full(len(trace), np.inf)
    for i, points in enumerate(trace):
        if len(points) < 2:
            continue
        length[i] = float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
        segment = rules.segment_clearance(points[:-1], points[1:],
                                          np.broadcast_to(boulders[i], (len(points) - 1, *boulders[i].shape)),
                                          boulder_radius_m)
        clearance[i] = float(np.min(segment))
    return length, clearance
