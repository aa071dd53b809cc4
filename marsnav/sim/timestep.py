"""A duration as a whole number of physics steps: the one check behind every ``advance`` and
``record_states`` (MuJoCo, the sim node's plants; the DART library words its own the same way)."""

from __future__ import annotations

import math


def whole_steps(call: str, seconds: float, step_s: float, at_least: int = 0) -> int:
    """``seconds`` as a whole number of ``step_s`` steps, at least ``at_least`` (0 or 1).

    Raises:
        ValueError: naming ``call``, when ``seconds`` is negative, not finite, fewer than
            ``at_least`` steps, or not within 1e-6 of a whole number of steps.
    """
    exact = seconds / step_s
    whole = round(exact) if math.isfinite(exact) else -1
    if exact < 0 or whole < at_least or abs(exact - whole) > 1e-6:
        kind = "positive" if at_least > 0 else "non-negative"
        raise ValueError(f"{call}({seconds!r}) must be a {kind} multiple of the {step_s} s timestep")
    return whole
