"""Controllers: nominal baselines, the heading controller and deployment kinematics (F1)."""

from marsnav.controllers.heading import (
    ALIGN_TOLERANCE_RAD,
    MAX_SPEED_M_S,
    MAX_TURN_RATE_RAD_S,
    HeadingController,
    cycles_to_align,
    heading_command,
    heading_error_rad,
    stop_in_target,
)
from marsnav.controllers.kinematics import DEFAULT_F1_MAX_CYCLES, rollout_f1
from marsnav.controllers.nominal import RandomDirectionPolicy, StraightLinePolicy

__all__ = [
    "ALIGN_TOLERANCE_RAD", "DEFAULT_F1_MAX_CYCLES", "MAX_SPEED_M_S", "MAX_TURN_RATE_RAD_S",
    "HeadingController", "RandomDirectionPolicy", "StraightLinePolicy", "cycles_to_align",
    "heading_command", "heading_error_rad", "rollout_f1", "stop_in_target",
]
