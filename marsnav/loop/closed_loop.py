"""The closed loop every fidelity runs: observe → policy → filter → controller → plant → judge.

One control cycle for the live rovers of a batch (:func:`cycle`), and whole episodes
(:func:`run_closed_loop`): the plant says where the rovers are, the policy sees the observation
of its layout, :meth:`ControlStack.decide` turns its output into a command, the plant executes it
for one period and :class:`EpisodeTracker` judges the new pose. Finished rovers leave the batch,
so a batch costs as much as its longest episode's live rows. The training env
(:mod:`marsnav.loop.vec_env`) steps the same :func:`cycle`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.config import EnvConfig
from marsnav.env.observation import build_observation
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import FloatArray, Plant, Policy, Rows
from marsnav.loop.stack import ControlStack, Decision
from marsnav.loop.tracker import EpisodeBatch, EpisodeTracker


@dataclass(frozen=True)
class Cycle:
    """What one control cycle of ``rows`` saw and decided (for logs and videos)."""

    rows: Rows
    time_s: FloatArray
    """``(n,)`` time at the start of the cycle (s since the episode began)."""
    position: FloatArray
    yaw: FloatArray
    observation: NDArray[np.float32]
    distance: FloatArray
    """``(n,)`` distance to the nearest boulder edge (m)."""
    direction: FloatArray
    """``(n, 2)`` unit vector to the nearest boulder's centre."""
    decision: Decision


CycleObserver = Callable[[Cycle], None]


def initial_yaw(yaw_rad: ArrayLike, n: int) -> FloatArray:
    """``yaw_rad`` as ``(n,)`` finite radians (0 = facing +x, as the SDF world spawns the rover)."""
    try:
        yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=np.float64), (n,)).copy()
    except ValueError:
        raise ValueError(f"initial_yaw_rad must be a scalar or have shape ({n},), got shape "
                         f"{np.shape(yaw_rad)}") from None
    if not np.all(np.isfinite(yaw)):
        raise ValueError(f"initial_yaw_rad must be finite (rad), got {yaw_rad!r}")
    return yaw


def observe(tracker: EpisodeTracker, plant: Plant, policy: Policy, rows: Rows
            ) -> tuple[FloatArray, FloatArray, NDArray[np.float32]]:
    """``(position, yaw, observation)`` of ``rows`` as the policy's layout wants it."""
    position, yaw = plant.pose(rows)
    distance, direction = tracker.nearest(rows)
    obs = build_observation(policy.observation_names, position, yaw, tracker.target[rows], distance, direction)
    return position, yaw, obs


def cycle(tracker: EpisodeTracker, plant: Plant, stack: ControlStack, rows: Rows, action: NDArray[np.floating],
          position: FloatArray, yaw: FloatArray) -> tuple[Decision, NDArray[np.int64]]:
    """Decide, execute one period and judge, for ``rows``; returns the decision and the outcomes."""
    decision = stack.decide(action, position, yaw, tracker.boulders[rows], tracker.target[rows])
    plant.apply(rows, decision.command)
    plant.advance(rows)
    new_position, new_yaw = plant.pose(rows)
    outcome = tracker.step(rows, new_position, new_yaw, decision.command, decision.intervened,
                           plant.trace(rows))
    return decision, outcome


def run_closed_loop(plant: Plant, policy: Policy, stack: ControlStack, scenarios: ScenarioBatch,
                    rules: EnvConfig, *, initial_yaw_rad: ArrayLike = 0.0, record_trajectories: bool = False,
                    on_cycle: CycleObserver | None = None) -> EpisodeBatch:
    """Run one episode per scenario to its end, all at once.

    Args:
        plant: where the rovers move (one slot per scenario).
        policy: ``.act(obs)``, observations of ``policy.observation_names``.
        stack: the decision of each cycle (filter and controller).
        scenarios: ``n`` scenarios; row ``i`` of the result is scenario ``i``.
        rules: the env's rules, ``max_steps`` being the fidelity's time limit in cycles.
        initial_yaw_rad: heading at the start, scalar or ``(n,)`` (0 faces +x).
        record_trajectories: keep every sample's position (and yaw).
        on_cycle: called with each :class:`Cycle` once it ran (what the rover saw and did).

    Returns:
        The :class:`EpisodeBatch`; its ``extra`` holds the plant's results (e.g. contacts).
        Same scenarios, policy and stack ⇒ the same result.
    """
    period = getattr(stack.controller, "dt_s", rules.dt_s)
    if period != rules.dt_s:
        raise ValueError(f"the controller's dt_s={period} differs from the rules' dt_s={rules.dt_s}; the "
                         "controller's period is the control period: build both from one configuration "
                         "(marsnav.compose.build_stack)")
    n = len(scenarios)
    rows = np.arange(n, dtype=np.intp)
    plant.reset(rows, scenarios, initial_yaw(initial_yaw_rad, n))
    tracker = EpisodeTracker(n, rules, record_trajectories)
    tracker.start(rows, scenarios, *plant.pose(rows))
    while tracker.live.size:
        live = tracker.live
        time_s = tracker.steps[live] * rules.dt_s
        distance, direction = tracker.nearest(live)
        position, yaw, obs = observe(tracker, plant, policy, live)
        decision, _ = cycle(tracker, plant, stack, live, policy.act(obs), position, yaw)
        if on_cycle is not None:
            on_cycle(Cycle(live, time_s, position, yaw, obs, distance, direction, decision))
    return tracker.result(twist=stack.controller is not None, extra=plant.extras(rows))
