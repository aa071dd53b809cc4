"""Episode bookkeeping shared by every fidelity: outcomes, clearances, path length, interventions.

:class:`EpisodeTracker` follows a batch of rovers through their episodes: after every control
cycle it records the new pose, judges it with :func:`marsnav.env.rules.classify` (collision,
out of bounds, reached target, timeout, in that precedence) and keeps the smallest clearance at
the samples and along the path between them. Beside the assignment's rule (the reference point's
clearance) it keeps the physical one: the smallest clearance of the rover's plan-view footprint
(:mod:`marsnav.env.footprint`) over every period, and whether the footprint overlapped a boulder
(a *footprint breach*). :class:`EpisodeBatch` is what it reports, the same for F0 (assignment
kinematics), F1 (unicycle), F2 (physics) and F3 (the ROS graph).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env import rules
from marsnav.env.config import EnvConfig
from marsnav.env.footprint import (
    BOUND_SLACK_M,
    TWO_PI,
    placement_clearance,
    turn_and_drive_clearance_below,
)
from marsnav.env.rules import Event
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Command, FloatArray, Rows
from marsnav.rover_spec import Footprint, footprint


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
    min_footprint_clearance_m: NDArray[np.float64]
    """Smallest clearance (m) between the rover's plan-view footprint and a boulder over the
    episode, at the samples and along the path between them (:mod:`marsnav.env.footprint`;
    negative: they overlapped). F0 has no heading: the disk of the footprint's circumradius
    around the reference point, swept along the chord. Twist commands (F1): each period's turn
    in place and drive, both orders where the rover did both. With the plant's trace (F2, F3):
    each step of the trace, the heading interpolated between the samples' (an estimate: the
    physics reports the true contacts, ``extra["contacts"]``)."""
    footprint_breach: NDArray[np.bool_]
    """``min_footprint_clearance_m < 0``: the footprint overlapped a boulder (touching exactly
    is not a breach). The assignment's collision rule (``event``) judges the reference point
    only; this judges the rover's body. At F2 the breach that counts is the physical contact
    the plant reports (``extra["contacts"] > 0``); the campaign rows count those."""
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
        shape: the rover's plan-view footprint (default :func:`marsnav.rover_spec.footprint`).
        judge_footprint: keep the footprint's clearance (the default); the training ``VecEnv``,
            which reports no episode batch, turns it off and saves its cost (its batch's
            footprint fields would be NaN, not measured).
    """

    def __init__(self, n: int, config: EnvConfig, record_trajectories: bool = False,
                 shape: Footprint | None = None, judge_footprint: bool = True) -> None:
        self.config = config
        self.record = record_trajectories
        self.judge_footprint = judge_footprint
        self.shape = footprint() if shape is None else shape
        self._reach_m = self.shape.circumradius_m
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
        self.min_footprint = np.full(n, np.inf)
        self._footprint_seed = np.full(n, np.inf)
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
        # Each period's footprint sweep includes both its samples, so the first covers the start.
        # The start's clearance at the start heading is a value a twist plant's episode attains:
        # the bound the first period's exact computations are skipped against.
        self.min_footprint[rows] = np.inf if self.judge_footprint else np.nan
        if self.judge_footprint:
            self._footprint_seed[rows] = np.min(placement_clearance(
                np.asarray(position, dtype=np.float64)[:, None, :], np.asarray(yaw, dtype=np.float64)[:, None],
                scenarios.boulders, self.config.boulder_radius_m, self.shape), axis=-1, initial=np.inf)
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

        The footprint's clearance of the period (see :attr:`EpisodeBatch.min_footprint_clearance_m`):
        without a twist (F0) the circumradius disk along the path; with one, the executed turn
        (:func:`executed_sweep`) and drive in both orders, or, with a trace, the same for every
        step of the trace at interpolated headings.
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
        chord = None
        if trace is None:
            self.path[rows] += np.hypot(*(new_position - old).T)
            chord = rules.segment_distance(old, new_position, boulders)  # (n, k)
            segment = rules.edge_clearance(chord, config.boulder_radius_m)  # as rules.segment_clearance
        else:
            length, segment = _trace_measures(trace, boulders, config.boulder_radius_m)
            self.path[rows] += length
        self.min_seg[rows] = np.minimum(self.min_seg[rows], segment)
        if self.judge_footprint:
            if command.linear_m_s is None:  # no heading (F0): the circumradius disk along the path
                body = segment - self._reach_m
            else:
                sweep = executed_sweep(self.yaw[rows], new_yaw, command.angular_rad_s, config.dt_s)
                body = (self._period_footprint(rows, old, new_position, sweep, boulders, chord) if trace is None
                        else self._trace_footprint(rows, trace, old, new_position, sweep, boulders))
            self.min_footprint[rows] = np.minimum(self.min_footprint[rows], body)
        self.position[rows] = new_position
        self.yaw[rows] = new_yaw
        if self.record:
            self._samples.append((np.array(rows, dtype=np.intp), np.array(new_position, dtype=np.float64),
                                  np.array(new_yaw, dtype=np.float64)))
        outcome = rules.classify(new_position, self.target[rows], boulders, self.steps[rows], config)
        self.event[rows] = outcome
        self._running[np.asarray(rows)[outcome != Event.NONE]] = False
        return outcome

    def _footprint_near(self, start: FloatArray, end: FloatArray, yaw: FloatArray, sweep: FloatArray,
                        boulders: FloatArray, chord: FloatArray, best: FloatArray) -> FloatArray:
        """Smallest footprint clearance ``(m,)`` of ``m`` turn-and-drive motions (``start``,
        ``end`` ``(m, 2)``, ``yaw``, ``sweep`` ``(m,)``) from their boulders ``(m, k, 2)``: exact
        where it is below ``best`` ``(m,)``, else at least ``best`` (``inf`` or a clearance the
        motion attains), so that ``min(best, result)`` is exact.

        ``chord`` ``(m, k)``: each boulder centre's distance to the reference point's path. No
        part of the rover is farther than the circumradius from the reference point, so a
        boulder with ``chord − r − circumradius ≥ best`` is left out (usually all but one);
        :func:`marsnav.env.footprint.turn_and_drive_clearance_below` sweeps the others only
        where it matters.
        """
        radius = self.config.boulder_radius_m
        row, boulder = np.nonzero(chord - (radius + self._reach_m) < (best + BOUND_SLACK_M)[:, None])
        smallest = np.full(len(chord), np.inf)
        if row.size:
            value = turn_and_drive_clearance_below(start[row], end[row], yaw[row], sweep[row], boulders[row, boulder],
                                                   radius, best[row], group=row, shape=self.shape)
            _reduce_min(smallest, row, value)
        return smallest

    def _footprint_bound(self, rows: Rows | int) -> FloatArray:
        """A footprint clearance the episode attains so far (the smallest of the periods', or the
        start's for a twist plant): what a period's exact computations are skipped against."""
        return np.minimum(self.min_footprint[rows], self._footprint_seed[rows])

    def _period_footprint(self, rows: Rows, old: FloatArray, new: FloatArray, sweep: FloatArray,
                          boulders: FloatArray, chord: FloatArray) -> FloatArray:
        """The footprint's clearance ``(n,)`` over the period of a twist plant without a trace
        (F1): a turn in place by ``sweep`` and a drive from ``old`` to ``new``, either order."""
        return self._footprint_near(old, new, self.yaw[rows], sweep, boulders, chord, self._footprint_bound(rows))

    def _trace_footprint(self, rows: Rows, trace: list[FloatArray], old: FloatArray, new: FloatArray,
                         sweep: FloatArray, boulders: FloatArray) -> FloatArray:
        """The same along each row's trace ``(m_i, 2)`` (positions only): every step of it a turn
        and a drive, the heading interpolated in time (the trace's points are evenly timed)
        from the old sample's to the new one's."""
        clearance = np.full(len(trace), np.inf)
        for i, (row, points) in enumerate(zip(np.asarray(rows).tolist(), trace)):
            points = np.asarray(points, dtype=np.float64)
            if len(points) < 2:
                points = np.stack([old[i], new[i]])
            yaws = self.yaw[row] + sweep[i] * np.linspace(0.0, 1.0, len(points))
            steps = len(points) - 1
            near = np.broadcast_to(boulders[i], (steps, *boulders[i].shape))
            chord = rules.segment_distance(points[:-1], points[1:], near)
            clearance[i] = np.min(self._footprint_near(points[:-1], points[1:], yaws[:-1], np.diff(yaws), near,
                                                       chord, np.full(steps, self._footprint_bound(row))))
        return clearance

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
            min_footprint_clearance_m=self.min_footprint[rows], footprint_breach=self.min_footprint[rows] < 0,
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


def executed_sweep(yaw_before: FloatArray, yaw_after: FloatArray, angular_rad_s: FloatArray | None,
                   dt_s: float) -> FloatArray:
    """The signed turn (rad) a plant executed between two samples, ``(n,)``: the heading change,
    on the branch (``± 2π·j``) nearest the commanded turn ``angular_rad_s · dt_s``.

    Plants wrap headings into ``(−π, π]``, so the change alone gives the turn only up to whole
    revolutions, and the shorter way is not assumed: the command says which way the rover went
    (a command that was not in force for the whole period, e.g. behind latency, still picks the
    right branch while the executed turn is within π of it). Without a command (``None``) the
    change itself, brought into ``[−π, π]``. A heading kept bit for bit gives exactly 0.
    """
    change = np.asarray(yaw_after, dtype=np.float64) - np.asarray(yaw_before, dtype=np.float64)
    commanded = 0.0 if angular_rad_s is None else np.asarray(angular_rad_s, dtype=np.float64) * dt_s
    return change + TWO_PI * np.round((commanded - change) / TWO_PI)


def _reduce_min(smallest: FloatArray, rows: Rows, values: FloatArray) -> None:
    """``smallest[r] = min(smallest[r], values of r)`` for each row ``r`` in ``rows`` (sorted)."""
    starts = np.empty(len(rows), dtype=bool)
    starts[0] = True
    np.not_equal(rows[1:], rows[:-1], out=starts[1:])
    first = np.flatnonzero(starts)
    at = rows[first]
    smallest[at] = np.minimum(smallest[at], np.minimum.reduceat(values, first))
