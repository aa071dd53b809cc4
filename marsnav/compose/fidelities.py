"""Episodes at a fidelity: the plant of each fidelity, and :func:`rollout` through the closed loop.

==========  ==========================================================  =========================
fidelity    what moves the rover                                        plant
==========  ==========================================================  =========================
F0          the assignment's kinematics, ``x' = x + w*·Δt``             :class:`HolonomicPlant`
F1          turn in place or drive along the heading, 1 Hz              :class:`UnicyclePlant`
F2          physics built from the SDF world (MuJoCo; F2-dart: DART)   :mod:`marsnav.sim.plant`
F3          the ROS 2 graph (three processes, the sim node's plant)     ``marsnav deploy``
==========  ==========================================================  =========================
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from marsnav.compose.factory import FIDELITIES, PHYSICS_OF, build_stack
from marsnav.env.config import EnvConfig
from marsnav.env.scenario import ScenarioBatch
from marsnav.interfaces import Plant, Policy
from marsnav.loop.closed_loop import CycleObserver, run_closed_loop
from marsnav.loop.disturbance import disturb
from marsnav.loop.plants import HolonomicPlant, UnicyclePlant
from marsnav.loop.stack import ControlStack
from marsnav.loop.tracker import EpisodeBatch
from marsnav.sim.plant import physics_plant
from marsnav.system.config import SystemConfig


def episode_limit(config: SystemConfig, fidelity: str) -> EnvConfig:
    """The rules of an episode at ``fidelity``: ``config.env`` with the fidelity's time limit
    (the env's ``max_steps`` at F0, F1's cycle limit ``derived.f1_max_cycles`` at F1–F3). The
    one place the time limit of a fidelity is applied."""
    return config.env.replace(max_steps=config.derived.max_cycles(fidelity, config.env.max_steps))


def make_plant(fidelity: str, n: int, config: SystemConfig) -> Plant:
    """The plant of ``fidelity`` with ``n`` rover slots."""
    if fidelity == "F0":
        return HolonomicPlant(n, config.env.dt_s)
    if fidelity == "F1":
        return UnicyclePlant(n, config.env.dt_s)
    if fidelity in PHYSICS_OF:
        return physics_plant(n, config, PHYSICS_OF[fidelity])
    raise ValueError(f"unknown fidelity {fidelity!r}; choose from {', '.join(FIDELITIES)}")


def rollout(fidelity: str, policy: Policy, scenarios: ScenarioBatch, config: SystemConfig, *,
            stack: ControlStack | None = None, initial_yaw_rad: ArrayLike = 0.0,
            record_trajectories: bool = False, on_cycle: CycleObserver | None = None) -> EpisodeBatch:
    """One episode per scenario at ``fidelity``, with ``config``'s filter and controller (or
    ``stack``), its rules, the fidelity's time limit (:func:`episode_limit`) and its
    disturbances (:func:`marsnav.loop.disturbance.disturb`: none when every setting of
    ``config.disturbance`` is neutral; the wheel friction is the F2 world's own)."""
    stack = stack if stack is not None else build_stack(config, fidelity)
    rules = episode_limit(config, fidelity)
    plant = make_plant(fidelity, len(scenarios), config)
    driven, sensor = disturb(plant, len(scenarios), config)
    try:
        return run_closed_loop(driven, policy, stack, scenarios, rules, initial_yaw_rad=initial_yaw_rad,
                               record_trajectories=record_trajectories, on_cycle=on_cycle, sensor=sensor)
    finally:
        plant.close()
