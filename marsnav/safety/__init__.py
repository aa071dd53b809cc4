"""The CBF-QP safety filter (DESIGN.md §3): barrier functions, the filter and its three solvers,
the deployment margin, and the filter in the loop of the single env."""

from marsnav.safety.barriers import (
                                     WALL_NAMES,
                                     barrier_values,
                                     boulder_barrier,
                                     boulder_constraints,
                                     constraint_labels,
                                     constraint_rows,
                                     normalized_rows,
                                     residuals,
                                     satisfies,
                                     wall_barrier,
                                     wall_constraints,
)
from marsnav.safety.cbf_filter import DEFAULT_GAMMA, SOLVERS, CBFFilter
from marsnav.safety.deployment import DeploymentMargin, deployment_filter, deployment_margin
from marsnav.safety.result import FilterResult, SolverError
from marsnav.safety.wrapper import SafetyFilterWrapper

__all__ = [
    "CBFFilter", "DEFAULT_GAMMA", "DeploymentMargin", "FilterResult", "SOLVERS", "SafetyFilterWrapper",
    "SolverError", "WALL_NAMES", "barrier_values", "boulder_barrier", "boulder_constraints",
    "constraint_labels", "constraint_rows", "deployment_filter", "deployment_margin",
    "normalized_rows", "residuals", "satisfies", "wall_barrier", "wall_constraints",
]
