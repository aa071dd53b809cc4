"""The heading loop as a control system, modelled with python-control (docs/ARCHITECTURE.md, "Safety" and the controller).

Plant: while the rover turns in place its heading integrates the commanded rate held for one
period, ``ψ[k+1] = ψ[k] + Δt·ω[k]``, i.e. ``P(z) = Δt / (z − 1)``. Controller: the proportional
law ``ω = K·e`` with ``K = 1/Δt``, saturated at ``ω_max`` and switched off inside the alignment
tolerance (there the rover drives instead). Unsaturated, the closed loop is ``T(z) = KΔt /
(z − 1 + KΔt)``; with ``K = 1/Δt`` its pole is at ``z = 0``: a deadbeat loop that aligns in one
cycle. Saturated, the error shrinks by ``ω_maxΔt`` per cycle, so a turn of ``θ`` takes about
``ceil(|θ|/10°)`` cycles (exactly :func:`~marsnav.controllers.heading.cycles_to_align`).

The nonlinear simulation calls :func:`~marsnav.controllers.heading.heading_command` itself, so
the analysis is of the controller that runs, not of a re-typed copy. Angles are in radians in
the functions, degrees in the report (which is for people).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from marsnav.controllers.heading import HeadingController, cycles_to_align, heading_command

SMALL_TURN_DEG = 5.0
"""A turn the loop completes unsaturated (within one cycle's 10°)."""
LARGE_TURNS_DEG = (30.0, 90.0, 175.0)
"""Turns that saturate the rate limit: the response becomes a 10°-per-cycle ramp."""


def plant(dt_s: float = 1.0) -> control.TransferFunction:
    """``P(z) = Δt/(z − 1)``: heading (rad) per commanded turn rate (rad/s), held for ``dt_s``."""
    return control.tf([dt_s], [1.0, -1.0], dt=dt_s)


def closed_loop(gain_per_s: float, dt_s: float = 1.0) -> control.TransferFunction:
    """Unsaturated closed loop from the desired heading to the heading, ``KP/(1 + KP)``."""
    return control.feedback(gain_per_s * plant(dt_s), 1)


def closed_loop_pole(gain_per_s: float, dt_s: float = 1.0) -> float:
    """The single closed-loop pole ``1 − K·Δt`` (stable iff ``0 < K·Δt < 2``)."""
    return 1.0 - gain_per_s * dt_s


def heading_loop_system(controller: HeadingController) -> control.NonlinearIOSystem:
    """The saturated loop as a discrete-time python-control I/O system.

    Input: desired heading ``r`` (rad). State: heading ``ψ`` (rad). Outputs: ``ψ`` and the
    commanded turn rate ``ω`` (rad/s). The update runs :func:`heading_command` on a unit
    velocity pointing at ``r``.
    """
    dt = controller.dt_s

    def rate(x: NDArray[np.float64], u: NDArray[np.float64]) -> float:
        velocity = np.array([math.cos(u[0]), math.sin(u[0])])
        _, angular = heading_command(
            np.float64(x[0]), velocity, max_turn_rate_rad_s=controller.max_turn_rate_rad_s,
            align_tolerance_rad=controller.align_tolerance_rad,
            max_speed_m_s=controller.max_speed_m_s, dt_s=dt)
        return float(angular)

    def update(t: float, x: NDArray[np.float64], u: NDArray[np.float64], params: Any) -> NDArray[np.float64]:
        return np.array([x[0] + dt * rate(x, u)])

    def output(t: float, x: NDArray[np.float64], u: NDArray[np.float64], params: Any) -> NDArray[np.float64]:
        return np.array([x[0], rate(x, u)])

    return control.nlsys(update, output, inputs=["r"], outputs=["psi", "omega"], states=["psi"],
                         dt=dt, name="heading_loop")


@dataclass(frozen=True)
class StepResponse:
    """One turn from heading 0 to ``turn_rad``: heading and commanded rate per cycle."""

    turn_rad: float
    cycles: NDArray[np.int64]
    heading_rad: NDArray[np.float64]
    rate_rad_s: NDArray[np.float64]
    linear_heading_rad: NDArray[np.float64]
    """The unsaturated linear model's response to the same step, for comparison."""

    @property
    def cycles_to_align(self) -> int:
        """First cycle at which the heading error is below the tolerance (the rover drives)."""
        aligned = np.flatnonzero(self.rate_rad_s == 0.0)
        return int(self.cycles[aligned[0]]) if aligned.size else -1


def step_response(controller: HeadingController, turn_rad: float, cycles: int = 25) -> StepResponse:
    """Simulate the saturated loop (and the linear model) for a step of ``turn_rad``."""
    time = np.arange(cycles + 1) * controller.dt_s
    response = control.input_output_response(
        heading_loop_system(controller), time, np.full(time.shape, turn_rad), X0=[0.0])
    linear = control.step_response(closed_loop(1.0 / controller.dt_s, controller.dt_s), T=time)
    return StepResponse(
        turn_rad=turn_rad, cycles=np.arange(cycles + 1), heading_rad=np.asarray(response.outputs[0]),
        rate_rad_s=np.asarray(response.outputs[1]),
        linear_heading_rad=turn_rad * np.asarray(linear.outputs).reshape(-1))


def simulated_cycles_to_align(controller: HeadingController, angles_rad: NDArray[np.float64]) -> NDArray[np.int64]:
    """Cycles to align for each angle, from the saturated I/O-system simulation."""
    horizon = int(math.ceil(math.pi / (controller.max_turn_rate_rad_s * controller.dt_s))) + 2
    return np.array([step_response(controller, float(a), horizon).cycles_to_align for a in angles_rad],
                    dtype=np.int64)


def _polynomial_z(coefficients: NDArray[np.float64]) -> str:
    """``[1, -1]`` -> ``"z - 1"`` (highest power first), for a one-line transfer function."""
    coefficients = np.trim_zeros(np.asarray(coefficients, dtype=np.float64), "f")
    degree = len(coefficients) - 1
    terms = []
    for power, c in zip(range(degree, -1, -1), coefficients):
        if c == 0 and degree > 0:
            continue
        base = "" if power == 0 else ("z" if power == 1 else f"z^{power}")
        magnitude = abs(c)
        text = f"{magnitude:g}" if (base == "" or magnitude != 1) else ""
        terms.append(("-" if c < 0 else "+", text + ("*" if text and base else "") + base))
    if not terms:
        return "0"
    first_sign, first = terms[0]
    return ("-" if first_sign == "-" else "") + first + "".join(f" {s} {t}" for s, t in terms[1:])


def transfer_function_text(tf: control.TransferFunction) -> str:
    """A SISO discrete transfer function on one line, e.g. ``"1 / (z - 1)"``."""
    num, den = _polynomial_z(tf.num[0][0]), _polynomial_z(tf.den[0][0])
    return f"{_parenthesize(num)} / {_parenthesize(den)}"


def _parenthesize(polynomial: str) -> str:
    return f"({polynomial})" if " " in polynomial else polynomial


def _complex_list(values: NDArray[np.complexfloating]) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(values)]


def analyze_heading(controller: HeadingController, angle_step_deg: float = 0.5) -> dict[str, Any]:
    """The full analysis as a JSON-ready dict, plus the step responses under ``"_responses"``.

    Keys: the transfer functions (as text), the closed-loop pole(s) and DC gain, the stable gain
    range, step-response summaries for the small and large turns, and cycles-to-align against
    the angle (simulated vs :func:`cycles_to_align` vs ``ceil(|θ|/ω_maxΔt)``; the comparison
    leaves out grid points exactly on a rounding edge, listed under ``rounding_edge_angles_deg``).
    """
    dt = controller.dt_s
    gain = 1.0 / dt
    loop = closed_loop(gain, dt)
    angles_deg = np.arange(angle_step_deg / 2, 180.0, angle_step_deg)
    angles = np.radians(angles_deg)
    simulated = simulated_cycles_to_align(controller, angles)
    formula = cycles_to_align(angles, controller.max_turn_rate_rad_s, controller.align_tolerance_rad, dt)
    ceil_rule = np.ceil(angles / (controller.max_turn_rate_rad_s * dt)).astype(np.int64)
    # At |θ| = k·ω_maxΔt or k·ω_maxΔt + tolerance rounding alone picks one of two counts.
    residue = np.mod(angles, controller.max_turn_rate_rad_s * dt)
    edge = np.minimum.reduce([residue, controller.max_turn_rate_rad_s * dt - residue,
                              np.abs(residue - controller.align_tolerance_rad)]) < 1e-9
    turns_deg = (SMALL_TURN_DEG, *LARGE_TURNS_DEG)
    responses = [step_response(controller, math.radians(t)) for t in turns_deg]
    return {
        "controller": {"max_turn_rate_deg_s": math.degrees(controller.max_turn_rate_rad_s),
                       "align_tolerance_deg": math.degrees(controller.align_tolerance_rad),
                       "max_speed_m_s": controller.max_speed_m_s, "dt_s": dt},
        "plant": transfer_function_text(plant(dt)),
        "proportional_gain_per_s": gain,
        "open_loop": transfer_function_text(gain * plant(dt)),
        "closed_loop": transfer_function_text(loop),
        "closed_loop_poles": _complex_list(control.poles(loop)),
        "closed_loop_dc_gain": float(np.real(control.dcgain(loop))),
        "stable_gain_range_per_s": [0.0, 2.0 / dt],
        "step_responses": [
            {"turn_deg": t, "saturated": abs(math.radians(t)) > controller.max_turn_rate_rad_s * dt,
             "cycles_to_align": r.cycles_to_align,
             "final_error_deg": math.degrees(r.turn_rad - r.heading_rad[-1]),
             "peak_rate_deg_s": math.degrees(float(np.max(np.abs(r.rate_rad_s)))),
             "linear_model_cycles_to_align": int(np.argmax(np.abs(r.turn_rad - r.linear_heading_rad)
                                                           < controller.align_tolerance_rad))}
            for t, r in zip(turns_deg, responses)],
        "cycles_to_align": {
            "angle_deg": angles_deg.tolist(), "simulated": simulated.tolist(),
            "formula": formula.tolist(), "ceil_rule": ceil_rule.tolist(),
            "rounding_edge_angles_deg": angles_deg[edge].tolist(),
            "simulated_equals_formula": bool(np.array_equal(simulated[~edge], formula[~edge])),
            "max_cycles": int(simulated.max()),
        },
        "_responses": responses,
    }
