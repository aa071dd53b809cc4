"""Controllers: nominal baselines, the heading controller and deployment kinematics (F1)."""

from marsnav.controllers.nominal import RandomDirectionPolicy, StraightLinePolicy

__all__ = ["RandomDirectionPolicy", "StraightLinePolicy"]
