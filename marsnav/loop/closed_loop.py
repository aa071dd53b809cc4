"""The closed loop every fidelity runs: observe → policy → filter → controller → plant → judge.

One control cycle for the live rovers of a batch (:func:`cycle`), and whole episodes
(:func:`run_closed_loop`): the plant says where the rovers are, the policy sees the observation
of its layout, :meth:`ControlStack.decide` turns its output into a command, the plant executes it
for one period and :class:`EpisodeTracker` judges the new pose. Finished rovers leave the batch,
so a batch costs as much as its longest episode's live rows. The training env
(:mod:`marsnav.loop.vec_env`) steps the same :func:`cycle`.

Under a disturbance (:mod:`marsnav.loop.disturbance`) a :class:`PoseSensor` stands between the
plant and the decision: the observation (its nearest boulder included), the policy and the stack
see the measured pose, while the plant (perhaps wrapped in actuation errors) moves the true rover
and the tracker judges the true pose. Without a sensor the loop is the undisturbed one, bit for bit.
A measurement that is the previous one again after the rover moved (a dropped pose) is stale, and
the decision holds the rover for that cycle (:mod:`marsnav.loop.stale_pose`, as ``motion_command``
does at F3); the true pose never repeats that way, so the rule only acts on a sensor's dropouts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env import rules as env_rules
from marsnav.env.config import EnvConfig
from marsnav.env.observation import build_observation
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import FloatArray, Plant, Policy, Rows
from marsnav.loop.disturbance import PoseSensor
from marsnav.loop.stack import ControlStack, Decision
from marsnav.loop.stale_pose import StalePose
from marsnav.loop.tracker import EpisodeBatch, EpisodeTracker


@dataclass(frozen=True)
class Cycle:
    """What one control cycle of ``rows`` saw and decided (for logs and videos)."""

    rows: Rows
    time_s: FloatArray
    """``(n,)`` time at the start of the cycle (s since the episode began)."""
    position: FloatArray
    """``(n, 2)`` the position the decision saw (under a disturbance, the measured one)."""
    yaw: FloatArray
    """``(n,)`` the heading the decision saw."""
    observation: NDArray[np.float32]
    distance: FloatArray
    """``(n,)`` distance to the nearest boulder edge (m), from ``position``."""
    direction: FloatArray
    """``(n, 2)`` unit vector to the nearest boulder's centre, from ``position``."""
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


def perceive(tracker: EpisodeTracker, plant: Plant, rows: Rows, sensor: PoseSensor | None = None
             ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(position (n, 2), yaw (n,), distance (n,), direction (n, 2))`` of ``rows`` as the
    decision sees them: the plant's pose and the tracker's nearest boulder, or with a ``sensor``
    the measured pose and the nearest boulder of the measured position."""
    position, yaw = plant.pose(rows)
    if sensor is None:
        distance, direction = tracker.nearest(rows)
        return position, yaw, distance, direction
    boulders = tracker.boulders[rows]
    position, yaw = sensor.measure(rows, position, yaw, boulders)
    distance, direction = env_rules.nearest_obstacle(position, boulders, tracker.config.boulder_radius_m)
    return position, yaw, distance, direction


def observe(tracker: EpisodeTracker, plant: Plant, policy: Policy, rows: Rows, sensor: PoseSensor | None = None
            ) -> tuple[FloatArray, FloatArray, NDArray[np.float32]]:
    """``(position, yaw, observation)`` of ``rows`` as the policy's layout wants it (measured by
    ``sensor`` when given, :func:`perceive`)."""
    position, yaw, distance, direction = perceive(tracker, plant, rows, sensor)
    obs = build_observation(policy.observation_names, position, yaw, tracker.target[rows], distance, direction)
    return position, yaw, obs


def cycle(tracker: EpisodeTracker, plant: Plant, stack: ControlStack, rows: Rows, action: NDArray[np.floating],
          position: FloatArray, yaw: FloatArray, held: NDArray[np.bool_] | None = None
          ) -> tuple[Decision, NDArray[np.int64]]:
    """Decide on ``position``/``yaw`` (what the decision sees, perhaps measured; ``held``: where
    it is stale), execute one period and judge the plant's true pose, for ``rows``; returns the
    decision and the outcomes."""
    decision = stack.decide(action, position, yaw, tracker.boulders[rows], tracker.target[rows], held)
    plant.apply(rows, decision.command)
    plant.advance(rows)
    new_position, new_yaw = plant.pose(rows)
    outcome = tracker.step(rows, new_position, new_yaw, decision.command, decision.intervened,
                           plant.trace(rows))
    return decision, outcome


def run_closed_loop(plant: Plant, policy: Policy, stack: ControlStack, scenarios: ScenarioBatch,
                    rules: EnvConfig, *, initial_yaw_rad: ArrayLike = 0.0, record_trajectories: bool = False,
                    on_cycle: CycleObserver | None = None, sensor: PoseSensor | None = None) -> EpisodeBatch:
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
        sensor: measures the pose the decision sees (:func:`marsnav.loop.disturbance.disturb`);
            None: the true pose.

    Returns:
        The :class:`EpisodeBatch`; its ``extra`` holds the plant's results (e.g. contacts).
        Same scenarios, policy, stack (and sensor settings) ⇒ the same result.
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
    if sensor is not None:
        sensor.reset(rows, scenarios)
    stale = StalePose(n, rules.dt_s)
    while tracker.live.size:
        live = tracker.live
        time_s = tracker.steps[live] * rules.dt_s
        position, yaw, distance, direction = perceive(tracker, plant, live, sensor)
        obs = build_observation(policy.observation_names, position, yaw, tracker.target[live], distance, direction)
        held = stale.stale(live, position, yaw)
        decision, _ = cycle(tracker, plant, stack, live, policy.act(obs), position, yaw, held)
        stale.commanded(live, decision.command)
        if on_cycle is not None:
            on_cycle(Cycle(live, time_s, position, yaw, obs, distance, direction, decision))
    return tracker.result(twist=stack.controller is not None, extra=plant.extras(rows))
