"""Shared test helpers: components built from the system configuration, as the code builds them."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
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


MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
"""The shipped policies of the checkout (the package data links to it)."""


def documented_training() -> dict[str, list[str]]:
    """``{NAME: marsnav train arguments}`` from the ``marsnav train …  # = NAME`` lines of
    ``models/README.md``: the one place the shipped policies' commands are written."""
    lines = re.findall(r"^marsnav train(.*?)#\s*=\s*(\w+)", (MODELS_DIR / "README.md").read_text(), re.MULTILINE)
    return {name: shlex.split(arguments) for arguments, name in lines}


PREFER_PYTHONPATH = ("import sys\nsys.meta_path[:] = [finder for finder in sys.meta_path\n"
                     "                  if type(finder).__name__ != 'ScikitBuildInplaceFinder']\n")
"""The head of a ``python -c`` program that runs a copy of marsnav from ``PYTHONPATH``: the
checkout's editable install (scikit-build-core, inplace) puts a finder for ``marsnav`` in front of
``sys.path``, which would import the checkout instead of the copy."""
