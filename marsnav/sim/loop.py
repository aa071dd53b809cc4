"""One 1 Hz control cycle of the deployed rover, against the simulation (DESIGN.md §4).

pose → :func:`marsnav.env.rules.observe` → policy → unit direction → ``w_nom = v·u`` → optional
safety filter → heading controller (zero inside the target) → DiffDrive. The same steps the ROS
``motion_command`` node takes; both F2 rollouts and ``marsnav sim`` call this one function.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env import rules
from marsnav.env.config import EnvConfig
from marsnav.env.scenario import Scenario


@dataclass(frozen=True)
class Cycle:
    """What one control cycle saw and commanded (metres, radians, m/s, rad/s)."""

    time_s: float
    position: NDArray[np.float64]
    yaw_rad: float
    observation: NDArray[np.float32]
    direction: NDArray[np.float64]
    """The policy's output, normalised (a zero vector means "stay")."""
    nominal: NDArray[np.float64]
    velocity: NDArray[np.float64]
    """The filtered velocity ``w*`` (``nominal`` without a filter)."""
    linear_m_s: float
    angular_rad_s: float

    @property
    def filter_active(self) -> bool:
        return bool(np.any(self.velocity != self.nominal))


def default_controller(config: EnvConfig) -> Any:
    """The assignment's heading controller with the env's speed and period."""
    from marsnav.controllers.heading import HeadingController

    return HeadingController(max_speed_m_s=config.speed_m_s, dt_s=config.dt_s)


def control_cycle(sim: Any, scenario: Scenario, policy: Any, safety_filter: Any, controller: Any,
                  config: EnvConfig) -> Cycle:
    """Read the pose, decide, and send the command to ``sim`` (which then holds it)."""
    from marsnav.controllers.heading import stop_in_target

    x, y, yaw = sim.pose()
    position = np.array([x, y])
    obs = rules.observe(position, scenario.target, scenario.boulders, config)
    action = np.asarray(policy.act(obs[None]), dtype=np.float64).reshape(-1, 2)[0]
    direction = rules.unit_direction(action, name="policy output")
    nominal = config.speed_m_s * direction
    velocity = nominal if safety_filter is None else np.asarray(
        safety_filter.filter(position, scenario.boulders, nominal), dtype=np.float64).reshape(2)
    linear, angular = controller.command(yaw, velocity)
    linear, angular = stop_in_target(linear, angular, position, scenario.target, config.target_half_size_m)
    linear, angular = float(linear), float(angular)
    sim.apply(linear, angular)
    return Cycle(sim.time_s, position, yaw, obs, direction, nominal, velocity, linear, angular)
