"""Controllers: the heading controller (assignment and certified rules) and nominal baselines."""

from marsnav.controllers.heading import (
    HeadingController,
    cycles_to_align,
    heading_command,
    heading_error_rad,
    stop_in_target,
)
from marsnav.controllers.nominal import RandomDirectionPolicy, StraightLinePolicy, TangentPolicy

__all__ = [
    "HeadingController", "RandomDirectionPolicy", "StraightLinePolicy", "TangentPolicy", "cycles_to_align",
    "heading_command", "heading_error_rad", "stop_in_target",
]
