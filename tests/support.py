"""Shared test helpers: components built from the system configuration, as the code builds them."""

from __future__ import annotations

from typing import Any

from marsnav.compose import build_controller, build_filter
from marsnav.controllers import HeadingController
from marsnav.safety import CBFFilter
from marsnav.system import SystemConfig

DEFAULT = SystemConfig()
"""The defaults: the deployment filter and the certified execution rule."""
ASSIGNMENT_RULE = {"rover.execution": "assignment", "rover.align_tolerance_deg": 1.0}
"""The settings of the assignment's exact execution rule (§6: 1°, then drive at ‖w*‖)."""
ASSIGNMENT_EXECUTION = DEFAULT.replace(**ASSIGNMENT_RULE)
"""The defaults with the assignment's execution rule (configs/assignment.yaml)."""
ASSIGNMENT = DEFAULT.replace(**{"filter.mode": "assignment"})
"""The assignment's filter: the env's 2 m rule exactly."""


def config(**settings: Any) -> SystemConfig:
    """``SystemConfig()`` with dotted settings changed: ``config(**{"filter.gamma": 1.0})``."""
    return DEFAULT.replace(**settings)


def assignment_filter(**settings: Any) -> CBFFilter:
    """The filter guarding the env's rule (``filter.mode: assignment``), other settings changed."""
    built = build_filter(ASSIGNMENT.replace(**settings))
    assert built is not None
    return built


def deployment_filter(**settings: Any) -> CBFFilter:
    """The deployment filter (footprint + margins), other settings changed."""
    built = build_filter(DEFAULT.replace(**settings))
    assert built is not None
    return built


def controller(**settings: Any) -> HeadingController:
    """The heading controller of ``SystemConfig()`` with settings changed."""
    return build_controller(DEFAULT.replace(**settings))


def prove(hypotheses: list[Any], claim: Any, timeout_ms: int = 30_000) -> Any:
    """z3's verdict on ``hypotheses ⇒ claim``: it asserts the hypotheses and the *negation* of the
    claim, so ``unsat`` means the claim holds for every real value of every symbol."""
    import z3

    solver = z3.Solver()
    solver.set("timeout", timeout_ms)
    solver.add(*hypotheses)
    solver.add(z3.Not(claim))
    return solver.check()
