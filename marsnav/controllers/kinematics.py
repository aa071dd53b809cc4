"""Fidelity F1, deployment kinematics (DESIGN.md §7): the deployed control loop on a unicycle.

The rover is a point at its reference point with a yaw. Every 1 Hz cycle it observes, asks the
policy for a direction, optionally filters the velocity, and the heading controller either turns
it in place or drives it straight ahead along its yaw — exactly what the ROS node commands and
DiffDrive executes, without any physics. It measures what turning in place costs in time, and
how far driving along a heading within 1° of the filtered velocity strays from ``w*``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.controllers.heading import HeadingController, stop_in_target
from marsnav.env import rules
from marsnav.env.config import DEFAULT_CONFIG, EnvConfig
from marsnav.env.interfaces import VelocityFilter
from marsnav.env.rollout import EpisodeBatch, EpisodeTracker, Policy
from marsnav.env.scenario import ScenarioBatch

_F0_STEPS = DEFAULT_CONFIG.max_steps
_WORST_TURN_CYCLES_PER_DRIVE = 2
_WORST_INITIAL_TURN_CYCLES = math.ceil(180.0 / 10.0)

DEFAULT_F1_MAX_CYCLES = _F0_STEPS * (1 + _WORST_TURN_CYCLES_PER_DRIVE) + _WORST_INITIAL_TURN_CYCLES
"""Default F1 time limit in 1 s cycles (618).

F1 must give the rover the same driving budget as F0 (200 steps of 0.5 m), plus the time turning
costs, or F1 would report turning as timeouts instead of as time. The worst case per episode:

* the first turn, up to 180° from the spawn heading (yaw 0): ``ceil(180°/10°) = 18`` cycles;
* at most two turning cycles per drive cycle afterwards: the sharpest steady turning the filter
  asks for is sliding along a guarded circle of radius ``R = 2 m`` at 0.5 m per step, a heading
  change of ``0.5/2 rad ≈ 14.3°`` per step, which the 10°/s limit turns in 2 cycles.

Hence ``200·(1 + 2) + 18 = 618`` cycles. For scale (``marsnav analyze f1-cost``, seed 0, 10,000
straight-line + ``CBFFilter()`` episodes) the longest successful F1 episode takes 140 cycles; with
``deployment_filter()`` over 100,000 episodes one success takes 404 cycles, more than twice F0's
limit. ``tests/test_controllers_f1_safety.py`` checks that turning stays within ``18 + 2·drive
cycles`` in every episode that does not time out. Runs that still time out (a straight-line rover
deadlocked in front of a boulder, or one that turns back and forth on a near-zero ``w*``) do so
because they make no progress, not because turning ran out of time.
"""


def rollout_f1(
    policy: Policy,
    scenarios: ScenarioBatch,
    safety_filter: VelocityFilter | None = None,
    controller: HeadingController | None = None,
    config: EnvConfig = DEFAULT_CONFIG,
    max_cycles: int = DEFAULT_F1_MAX_CYCLES,
    record_trajectories: bool = False,
    initial_yaw_rad: ArrayLike = 0.0,
) -> EpisodeBatch:
    """Run one episode per scenario in deployment kinematics, all at once.

    Each cycle: ``obs = observe(x)``; ``w_nom = v·unit_direction(policy.act(obs))``; ``w* =
    safety_filter.filter(x, boulders, w_nom)`` (or ``w_nom``); ``(linear, angular) =
    controller(yaw, w*)`` (zero inside the target); then the rover turns in place (``yaw +=
    angular·Δt``) or drives (``x += linear·(cos yaw, sin yaw)·Δt``), never both. Events come from
    :func:`marsnav.env.rules.classify` with ``max_steps = max_cycles``, in its precedence; a
    turning cycle leaves the position unchanged, so it can only end in ``timeout``. Finished
    rovers leave the batch, as in :func:`marsnav.env.rollout.rollout_f0`.

    Args:
        policy: ``.act(obs (N, 7) float32) -> directions (N, 2)``.
        scenarios: ``n`` scenarios; row ``i`` of the result is scenario ``i``.
        safety_filter: ``.filter(position (N, 2), boulders (N, k, 2), w_nom (N, 2)) -> (N, 2)``.
        controller: the heading controller; its ``dt_s`` must equal ``config.dt_s``. Default:
            the assignment's limits with ``max_speed_m_s = config.speed_m_s``.
        config: the rules (``max_steps`` is replaced by ``max_cycles``).
        max_cycles: time limit in cycles (see :data:`DEFAULT_F1_MAX_CYCLES`).
        record_trajectories: keep positions ``(steps + 1, 2)`` per episode in ``trajectories``
            and yaws ``(steps + 1,)`` in ``extra["yaw_trajectories"]``.
        initial_yaw_rad: heading at the start, scalar or shape ``(n,)``; 0 means facing +x,
            as the SDF world spawns the rover.

    Returns:
        An :class:`~marsnav.env.rollout.EpisodeBatch` (``steps`` counts cycles, turning ones
        included; ``interventions`` counts cycles where the filter changed the velocity) with
        ``extra``: ``turn_cycles`` and ``drive_cycles`` (int, ``(n,)``), ``final_yaw_rad``
        ``(n,)`` and ``final_position_m`` ``(n, 2)``.

    Same scenarios, policy state and filter ⇒ the same result (no randomness here).
    """
    if controller is None:
        controller = HeadingController(max_speed_m_s=config.speed_m_s, dt_s=config.dt_s)
    if controller.dt_s != config.dt_s:
        raise ValueError(f"controller.dt_s={controller.dt_s} differs from config.dt_s={config.dt_s}; "
                         "the controller's period is the environment's time step, make them equal")
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
        raise ValueError(f"max_cycles must be an integer >= 1, got {max_cycles!r} "
                         f"(default DEFAULT_F1_MAX_CYCLES = {DEFAULT_F1_MAX_CYCLES})")
    # The timeout is classify's own rule, so F1 cannot drift from F0's notion of it.
    config = config.replace(max_steps=int(max_cycles))
    n = len(scenarios)
    try:
        yaw = np.broadcast_to(np.asarray(initial_yaw_rad, dtype=np.float64), (n,)).copy()
    except ValueError:
        raise ValueError(f"initial_yaw_rad must be a scalar or have shape ({n},), got shape "
                         f"{np.shape(initial_yaw_rad)}") from None
    if not np.all(np.isfinite(yaw)):
        raise ValueError(f"initial_yaw_rad must be finite (rad), got {initial_yaw_rad!r}")
    tracker = EpisodeTracker(scenarios, config, record_trajectories)
    turn_cycles = np.zeros(n, dtype=np.int64)
    drive_cycles = np.zeros(n, dtype=np.int64)
    yaw_traj = [[y] for y in yaw.tolist()] if record_trajectories else None
    while tracker.live.size:
        live = tracker.live
        pos, target, boulders, obs = tracker.observe()
        heading = yaw[live]
        nominal = config.speed_m_s * rules.unit_direction(policy.act(obs), name="policy output")
        velocity = nominal if safety_filter is None else np.asarray(
            safety_filter.filter(pos, boulders, nominal), dtype=np.float64)
        linear, angular = controller.command_batch(heading, velocity)
        linear, angular = stop_in_target(linear, angular, pos, target, config.target_half_size_m)
        step = (linear * config.dt_s)[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        yaw[live] = _wrap(heading + angular * config.dt_s)
        turn_cycles[live] += angular != 0.0
        drive_cycles[live] += linear != 0.0
        if yaw_traj is not None:
            for i, y in zip(live.tolist(), yaw[live].tolist()):
                yaw_traj[i].append(y)
        tracker.step(pos + step, np.any(velocity != nominal, axis=-1))
    extra = {"turn_cycles": turn_cycles, "drive_cycles": drive_cycles, "final_yaw_rad": yaw,
             "final_position_m": tracker.position}
    if yaw_traj is not None:
        extra["yaw_trajectories"] = [np.asarray(y) for y in yaw_traj]
    return tracker.result(extra)


def _wrap(angle_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Into ``(-π, π]``, touching only angles outside it (so an aligned heading keeps its bits)."""
    return np.where(angle_rad > math.pi, angle_rad - 2 * math.pi,
                    np.where(angle_rad <= -math.pi, angle_rad + 2 * math.pi, angle_rad))
