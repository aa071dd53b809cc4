"""Build the components from the system configuration: the one place that wires settings in.

Every command, the training, the campaigns, the physics sim, the world writer and the ROS nodes
build their filter, controller and stack here, so a setting changed in the configuration reaches
all of them.
"""

from __future__ import annotations

from marsnav.controllers.heading import HeadingController
from marsnav.controllers.nominal import TangentPolicy
from marsnav.env.config import EnvConfig
from marsnav.interfaces import Controller, VelocityFilter
from marsnav.loop.stack import ControlStack
from marsnav.safety.cbf_filter import CBFFilter
from marsnav.safety.pockets import PocketRule
from marsnav.system.config import SystemConfig

FIDELITIES = ("F0", "F1", "F2", "F2-dart")
"""The in-process fidelities: F0 the assignment's kinematics, F1 turn-or-drive unicycle, F2
physics built from the SDF world (MuJoCo; ``F2-dart``: Gazebo's own DART engine). F3 (the ROS
graph) runs through ``marsnav deploy``."""
PHYSICS_OF = {"F2": "mujoco", "F2-dart": "dart"}
"""The physics engine of each physics fidelity."""


def build_filter(config: SystemConfig) -> CBFFilter | None:
    """The safety filter ``config.filter`` describes (None for mode ``none``)."""
    derived = config.derived
    if derived.guarded_radius_m is None:
        return None
    env = config.env
    return CBFFilter(boulder_radius_m=env.boulder_radius_m, clearance_m=derived.filter_clearance_m,
                     gamma=config.filter.gamma, wall_margin_m=derived.wall_margin_m,
                     map_size_m=env.map_size_m, dt_s=env.dt_s, speed_m_s=env.speed_m_s,
                     solver=config.filter.solver)


def build_controller(config: SystemConfig) -> HeadingController:
    """The heading controller of ``config.rover`` (assignment or certified rule)."""
    rover, env = config.rover, config.env
    return HeadingController(max_turn_rate_rad_s=rover.max_turn_rate_rad_s,
                             align_tolerance_rad=rover.align_tolerance_rad,
                             max_speed_m_s=env.speed_m_s, dt_s=env.dt_s,
                             certified=rover.execution == "certified",
                             min_speed_fraction=rover.min_speed_fraction)


def build_stack(config: SystemConfig, fidelity: str) -> ControlStack:
    """Filter and controller of ``config`` for a fidelity: F0 moves by ``w*`` itself (no
    controller), the deployed fidelities F1–F3 turn and drive."""
    if fidelity not in FIDELITIES + ("F3",):
        raise ValueError(f"unknown fidelity {fidelity!r}; choose from {', '.join(FIDELITIES)} or F3")
    controller = None if fidelity == "F0" else build_controller(config)
    return assemble_stack(config.env, build_filter(config), controller, config.derived.pocket_near_m,
                          config.derived.arrival_half_size_m)


def assemble_stack(env: EnvConfig, safety_filter: VelocityFilter | None, controller: Controller | None = None,
                   pocket_near_m: float | None = None, arrival_half_size_m: float | None = None) -> ControlStack:
    """The stack of a given filter and controller on ``env``'s rules: the pocket rule acts within
    ``pocket_near_m`` of a guarded circle (None: no pocket rule; without a filter there is none);
    the rover stops in the square of ``arrival_half_size_m`` (None: the target square itself,
    for the F0 envs, which have no controller and so no stop rule).
    :func:`build_stack` builds every stack of a configuration through it; the single env's
    wrapper and the batched env, which are handed a filter, do too."""
    pockets = (None if safety_filter is None or pocket_near_m is None
               else PocketRule.for_filter(safety_filter, pocket_near_m))
    arrival = env.target_half_size_m if arrival_half_size_m is None else arrival_half_size_m
    return ControlStack(speed_m_s=env.speed_m_s, arrival_half_size_m=arrival,
                        safety_filter=safety_filter, controller=controller, pocket_rule=pockets)


def tangent_policy(config: SystemConfig) -> TangentPolicy:
    """The tangent planner for ``config``: round the disks its filter guards. Without a filter it
    rounds the disks the deployment filter would guard (the footprint and its margins): with
    nothing to correct it, a planner that grazed the env's 2 m rule would break it at the first
    error of a policy cloned from it."""
    env = config.env
    radius = config.derived.guarded_radius_m
    if radius is None:
        radius = config.replace(**{"filter.mode": "deployment"}).derived.guarded_radius_m
    return TangentPolicy(guarded_radius_m=radius, boulder_radius_m=env.boulder_radius_m,
                         target_half_size_m=env.target_half_size_m)
