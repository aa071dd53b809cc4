"""The CBF-QP safety filter: barrier functions, the filter and its three solvers, the deployment
margin, and the filter in the loop of the single env (docs/ARCHITECTURE.md, "Safety")."""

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
    "CBFFilter", "DeploymentMargin", "FilterResult", "SOLVERS", "SafetyFilterWrapper",
    "SolverError", "WALL_NAMES", "barrier_values", "boulder_barrier", "boulder_constraints",
    "constraint_labels", "constraint_rows", "largest_speed_along",
    "normalized_rows", "residuals", "satisfies", "wall_barrier", "wall_constraints",
]


def __getattr__(name: str):
    # The single env's wrapper needs Gymnasium, which the deployed install does not have.
    if name == "SafetyFilterWrapper":
        from marsnav.safety.wrapper import SafetyFilterWrapper

        return SafetyFilterWrapper
    raise AttributeError(f"module 'marsnav.safety' has no attribute {name!r}")
