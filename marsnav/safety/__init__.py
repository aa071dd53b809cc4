"""The CBF-QP safety filter: barrier functions, the filter and its three solvers, and the deployment
margin (docs/ARCHITECTURE.md, "Safety"). The filter in the loop of the single env is
:class:`marsnav.compose.filtered_env.SafetyFilterWrapper`."""

from marsnav.safety.barriers import (
    WALL_NAMES,
    barrier_values,
    boulder_barrier,
    boulder_constraints,
    constraint_labels,
    constraint_rows,
    largest_speed_along,
    normalized_rows,
    residuals,
    satisfies,
    wall_barrier,
    wall_constraints,
)
from marsnav.safety.cbf_filter import SOLVERS, CBFFilter
from marsnav.safety.deployment import DeploymentMargin
from marsnav.safety.result import FilterResult, SolverError

__all__ = [
    "CBFFilter", "DeploymentMargin", "FilterResult", "SOLVERS",
    "SolverError", "WALL_NAMES", "barrier_values", "boulder_barrier", "boulder_constraints",
    "constraint_labels", "constraint_rows", "largest_speed_along",
    "normalized_rows", "residuals", "satisfies", "wall_barrier", "wall_constraints",
]

