"""A duration as a whole number of physics steps: the one check behind every ``advance`` and
``record_states`` (MuJoCo, DART, the sim node's plants; the DART library words its own the same
way, with the same bound)."""

from __future__ import annotations

from marsnav.sdf.physics import step_count

MAX_STEPS_PER_CALL = 1_000_000
"""Most steps one ``advance`` may run (``kMaxStepsPerCall`` in ``native/dart_plant``): 4000 s of
sim time at the worlds' 4 ms step, 100 s at the smallest step a world may have
(:data:`marsnav.sdf.physics.MIN_STEP_S`). A control loop advances one period (1 s) at a time;
a call asking for more is a mistake (``advance(1e17)``), and is refused rather than run for
centuries or, converted to a native integer, silently not at all."""


def whole_steps(call: str, seconds: float, step_s: float, at_least: int = 0) -> int:
    """``seconds`` as a whole number of ``step_s`` steps, at least ``at_least`` (0 or 1) and at
    most :data:`MAX_STEPS_PER_CALL`.

    Raises:
        ValueError: naming ``call``, when ``seconds`` is negative, not finite, fewer than
            ``at_least`` steps, not within 1e-6 of a whole number of steps, or more than
            :data:`MAX_STEPS_PER_CALL` steps.
    """
    whole = step_count(seconds, step_s)
    if whole is None or whole < at_least:
        kind = "positive" if at_least > 0 else "non-negative"
        raise ValueError(f"{call}({seconds!r}) must be a {kind} multiple of the {step_s} s timestep")
    if whole > MAX_STEPS_PER_CALL:
        raise ValueError(f"{call}({seconds!r}) is {whole:.3g} steps of the {step_s} s timestep, more than "
                         f"the {MAX_STEPS_PER_CALL} one call may run; advance in shorter calls")
    return whole
