"""Build the components from the system configuration: the one place that wires settings in.

Every command, the training, the campaigns, the physics sim, the world writer and the ROS nodes
build their filter, controller and stack here, so a setting changed in the configuration reaches
all of them.
"""

from __future__ import annotations

from marsnav.controllers.heading import HeadingController
from marsnav.loop.stack import ControlStack
from marsnav.safety.cbf_filter import CBFFilter
from marsnav.system.config import SystemConfig

FIDELITIES = ("F0", "F1", "F2")
"""The in-process fidelities: F0 the assignment's kinematics, F1 turn-or-drive unicycle, F2
physics built from the SDF world. F3 (the ROS graph) runs through ``marsnav deploy``."""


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
    return ControlStack(speed_m_s=config.env.speed_m_s, target_half_size_m=config.env.target_half_size_m,
                        safety_filter=build_filter(config), controller=controller)
