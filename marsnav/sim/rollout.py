"""Fidelity F2: episodes in the MuJoCo physics of each scenario's SDF world.

Each scenario's world is generated in memory (:func:`marsnav.sdf.world_sdf`), read back by the
SDF reader and built into MuJoCo, so F2 runs exactly the file Gazebo would. Episodes are
sequential (one physics model each); a campaign parallelises over processes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from marsnav.env import rules
from marsnav.env.config import DEFAULT_CONFIG, EnvConfig
from marsnav.env.rollout import EpisodeBatch
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario, ScenarioBatch
from marsnav.sdf.world import world_sdf
from marsnav.sim.loop import control_cycle, default_controller
from marsnav.sim.mjcf import DEFAULT_PHYSICS, PhysicsOptions
from marsnav.sim.simulation import Simulation, load_world_text


def simulate_scenario(scenario: Scenario, options: PhysicsOptions = DEFAULT_PHYSICS,
                      config: EnvConfig = DEFAULT_CONFIG) -> Simulation:
    """The simulation of ``scenario``'s world, built from its SDF text in memory."""
    return load_world_text(world_sdf(scenario, config=config), "<scenario world>", options)


def _default_max_cycles() -> int:
    from marsnav.controllers.kinematics import DEFAULT_F1_MAX_CYCLES

    return DEFAULT_F1_MAX_CYCLES


def rollout_f2(policy: Any, scenarios: ScenarioBatch, safety_filter: Any = None, controller: Any = None,
               config: EnvConfig = DEFAULT_CONFIG, max_cycles: int | None = None,
               record_trajectories: bool = False,
               options: PhysicsOptions = DEFAULT_PHYSICS) -> EpisodeBatch:
    """Run one closed-loop episode per scenario in the physics.

    Each 1 Hz cycle: :func:`marsnav.sim.loop.control_cycle` (pose → observe → policy → filter →
    heading controller → DiffDrive), then ``advance(Δt)``. The outcome follows
    :func:`marsnav.env.rules.classify` on the reference point with ``max_steps = max_cycles``, as
    F1; physical rover–boulder contacts do not end an episode (nothing stops a real rover that
    touched a rock), they are counted.

    Args:
        policy: ``.act(obs (N, 7)) -> directions (N, 2)``.
        scenarios: ``n`` scenarios; row ``i`` of the result is scenario ``i``.
        safety_filter: ``.filter(position (2,), boulders (k, 2), w_nom (2,)) -> (2,)`` or None.
        controller: heading controller (default: the assignment's limits, ``config``'s speed).
        config: the rules.
        max_cycles: time limit in cycles (default: F1's, ``DEFAULT_F1_MAX_CYCLES``).
        record_trajectories: keep the reference point at every cycle, ``(steps + 1, 2)``, and
            yaws in ``extra["yaw_trajectories"]``.
        options: physics choices.

    Returns:
        An :class:`~marsnav.env.rollout.EpisodeBatch` with ``extra``: ``contacts`` (int ``(n,)``,
        rover–boulder touches), ``contact_time_s`` ``(n,)`` (time any part touched a boulder),
        ``contact_events`` (per episode, the
        :class:`~marsnav.sim.Contact` list), ``final_yaw_rad`` ``(n,)``, ``final_position_m``
        ``(n, 2)``, ``sim_time_s`` and ``wall_time_s`` ``(n,)``.
    """
    import time

    controller = controller or default_controller(config)
    max_cycles = _default_max_cycles() if max_cycles is None else max_cycles
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
        raise ValueError(f"max_cycles must be an integer >= 1, got {max_cycles!r}")
    cfg = config.replace(max_steps=int(max_cycles))
    n = len(scenarios)
    event = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    interventions = np.zeros(n, dtype=np.int64)
    path = np.zeros(n)
    min_clear = np.zeros(n)
    min_seg = np.zeros(n)
    contacts = np.zeros(n, dtype=np.int64)
    contact_time = np.zeros(n)
    final_yaw = np.zeros(n)
    final_pos = np.zeros((n, 2))
    wall = np.zeros(n)
    events: list[list[Any]] = []
    trajectories: list[np.ndarray] = []
    yaw_trajectories: list[np.ndarray] = []
    for i, scenario in enumerate(scenarios):
        start = time.perf_counter()
        sim = simulate_scenario(scenario, options, config)
        try:
            position = np.array(sim.pose()[:2])
            traj, yaws = [position.copy()], [sim.pose()[2]]
            min_clear[i] = min_seg[i] = float(rules.nearest_obstacle(position, scenario.boulders,
                                                                     config.boulder_radius_m)[0])
            outcome = Event.NONE
            while outcome == Event.NONE:
                trail_start = len(sim.trail) - 1
                cycle = control_cycle(sim, scenario, policy, safety_filter, controller, cfg)
                sim.advance(cfg.dt_s)
                steps[i] += 1
                interventions[i] += cycle.filter_active
                x, y, yaw = sim.pose()
                new = np.array([x, y])
                # Between samples the physics path is not a straight chord: use the 10 Hz trail.
                trail = np.asarray(sim.trail[trail_start:])
                path[i] += float(np.sum(np.hypot(*np.diff(trail, axis=0).T))) if len(trail) > 1 else 0.0
                clear = float(rules.nearest_obstacle(new, scenario.boulders, config.boulder_radius_m)[0])
                min_clear[i] = min(min_clear[i], clear)
                if len(trail) > 1:
                    seg = rules.segment_clearance(trail[:-1], trail[1:],
                                                  np.broadcast_to(scenario.boulders, (len(trail) - 1, *scenario.boulders.shape)),
                                                  config.boulder_radius_m)
                    min_seg[i] = min(min_seg[i], float(np.min(seg)))
                if record_trajectories:
                    traj.append(new.copy())
                    yaws.append(yaw)
                outcome = Event(int(rules.classify(new, scenario.target, scenario.boulders, steps[i], cfg)))
            event[i] = outcome
            contacts[i] = len(sim.contacts())
            contact_time[i] = sim.contact_time_s
            events.append(list(sim.contacts()))
            final_yaw[i] = yaw
            final_pos[i] = new
            if record_trajectories:
                trajectories.append(np.asarray(traj))
                yaw_trajectories.append(np.asarray(yaws))
        finally:
            sim.close()
        wall[i] = time.perf_counter() - start
    extra: dict[str, Any] = {"contacts": contacts, "contact_time_s": contact_time, "contact_events": events, "final_yaw_rad": final_yaw,
                             "final_position_m": final_pos, "sim_time_s": steps * cfg.dt_s,
                             "wall_time_s": wall}
    if record_trajectories:
        extra["yaw_trajectories"] = yaw_trajectories
    return EpisodeBatch(event=event, steps=steps, time_s=steps * cfg.dt_s, min_clearance_m=min_clear,
                        min_segment_clearance_m=min_seg, interventions=interventions, path_length_m=path,
                        trajectories=trajectories if record_trajectories else None, extra=extra)
