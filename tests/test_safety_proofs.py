"""Machine-checked proofs (z3) of the lemmas the safety filter rests on (DESIGN.md §3).

Each proof states the hypotheses, asserts the *negation* of the claim and checks that z3 finds
no real-number model: ``unsat`` means the claim holds for every real value of every symbol, not
only for the defaults. A sanity check beside each proof shows that dropping a hypothesis makes
the negation satisfiable, so the proof is not vacuous.
"""

from __future__ import annotations

import math

import pytest

z3 = pytest.importorskip("z3")

from support import ASSIGNMENT_EXECUTION, DEFAULT, prove  # noqa: E402

from marsnav.compose import build_filter, build_stack  # noqa: E402
from marsnav.safety.deployment import DeploymentMargin  # noqa: E402

EXECUTION_CONFIGS = {
    "assignment": ASSIGNMENT_EXECUTION,
    "certified": DEFAULT,
}
"""The deployment filter under both execution rules: the assignment's drives along a heading up
to the alignment tolerance off ``w*`` (ε = tolerance); the certified rule drives only motions
every CBF row certifies (ε = 0)."""


def _reals(names: str):
    return z3.Reals(names)


# -- one-step lemma: boulders ----------------------------------------------------------------------

def _boulder_setup():
    px, py, wx, wy, r, gamma, dt = _reals("px py wx wy r gamma dt")
    h = px * px + py * py - r * r
    h_next = (px + wx * dt) ** 2 + (py + wy * dt) ** 2 - r * r
    row = 2 * dt * (px * wx + py * wy) >= -gamma * h
    base = [dt > 0, gamma > 0, gamma <= 1, r >= 0]
    return base, row, h, h_next, gamma


def test_one_step_lemma_boulder_linear_row_implies_discrete_cbf_condition():
    """``2Δt·pᵀw ≥ −γ·h(x)`` ⇒ ``h(x + wΔt) ≥ (1 − γ)·h(x)`` for every real state and velocity."""
    base, row, h, h_next, gamma = _boulder_setup()
    assert prove(base + [row], h_next >= (1 - gamma) * h) == z3.unsat


def test_one_step_lemma_is_not_vacuous():
    base, row, h, h_next, gamma = _boulder_setup()
    assert prove(base, h_next >= (1 - gamma) * h) == z3.sat  # without the row it fails


def test_forward_invariance_boulder():
    base, row, h, h_next, gamma = _boulder_setup()
    assert prove(base + [row, h >= 0], h_next >= 0) == z3.unsat


def test_zero_velocity_is_feasible_in_the_safe_set():
    px, py, r, gamma, dt = _reals("px py r gamma dt")
    h = px * px + py * py - r * r
    wall_h = z3.Real("hw")
    claim = z3.And(2 * dt * (px * 0 + py * 0) >= -gamma * h, dt * 0 >= -gamma * wall_h)
    assert prove([dt > 0, gamma > 0, gamma <= 1, h >= 0, wall_h >= 0], claim) == z3.unsat


# -- walls -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("side", [1, -1])
def test_wall_row_is_exactly_the_discrete_cbf_condition(side):
    # h = side·(x − x_wall): x ≥ m (side +1) or x ≤ L − m (side −1); the row is side·Δt·w ≥ −γh.
    x, w, wall, gamma, dt = _reals("x w wall gamma dt")
    h = side * (x - wall)
    h_next = side * (x + w * dt - wall)
    row = side * dt * w >= -gamma * h
    base = [dt > 0, gamma > 0, gamma <= 1]
    assert prove(base, row == (h_next >= (1 - gamma) * h)) == z3.unsat  # equivalence, not only ⇒
    assert prove(base + [row, h >= 0], h_next >= 0) == z3.unsat
    assert prove(base + [h >= 0], h_next >= 0) == z3.sat


# -- deployment margin -----------------------------------------------------------------------------

def test_heading_error_displacement_bound():
    """A step of length ℓ along a heading within ε of the commanded one ends at most ℓ·ε away.

    With unit vectors ``u`` (driven) and ``c`` (commanded), ``u·c ≥ cos ε``, and the classical
    bound ``cos ε ≥ 1 − ε²/2`` (checked numerically below): ``‖ℓu − ℓc‖² ≤ (ℓε)²``."""
    ux, uy, cx, cy, length, eps, cos_eps = _reals("ux uy cx cy length eps cos_eps")
    hyp = [ux * ux + uy * uy == 1, cx * cx + cy * cy == 1, length >= 0, eps >= 0,
           cos_eps >= 1 - eps * eps / 2, ux * cx + uy * cy >= cos_eps]
    err2 = (length * ux - length * cx) ** 2 + (length * uy - length * cy) ** 2
    assert prove(hyp, err2 <= (length * eps) ** 2) == z3.unsat
    for e in (1e-6, math.radians(1), 0.5, 1.5):
        assert math.cos(e) >= 1 - e * e / 2


def test_cauchy_schwarz_in_the_plane():
    qx, qy, ex, ey = _reals("qx qy ex ey")
    dot = qx * ex + qy * ey
    assert prove([], dot * dot <= (qx * qx + qy * qy) * (ex * ex + ey * ey)) == z3.unsat


def _norm(name: str, x, y):
    """A symbol equal to ``‖(x, y)‖``: non-negative with the right square."""
    s = z3.Real(name)
    return s, [s >= 0, s * s == x * x + y * y]


def test_dot_product_bounded_by_norms():
    qx, qy, ex, ey = _reals("qx qy ex ey")
    nq, hq = _norm("nq", qx, qy)
    ne, he = _norm("ne", ex, ey)
    dot = qx * ex + qy * ey
    cauchy_schwarz = dot * dot <= (qx * qx + qy * qy) * (ex * ex + ey * ey)  # proved above
    assert prove(hq + he + [cauchy_schwarz], dot >= -nq * ne) == z3.unsat


def test_reverse_triangle_inequality():
    """``‖q + e‖ ≥ ‖q‖ − ‖e‖`` for every pair of plane vectors."""
    qx, qy, ex, ey = _reals("qx qy ex ey")
    nq, hq = _norm("nq", qx, qy)
    ne, he = _norm("ne", ex, ey)
    ns, hs = _norm("ns", qx + ex, qy + ey)
    dot_bound = qx * ex + qy * ey >= -nq * ne  # proved above
    assert prove(hq + he + hs + [dot_bound], ns >= nq - ne) == z3.unsat


def test_deployment_margin_keeps_the_true_position_outside_the_physical_radius():
    """Measured pose within ``δ`` of the true one; the filter's planned end point ``q`` is outside
    the guarded radius ``R_g`` (one-step lemma); the executed displacement differs from the
    planned one by at most ``e = vΔtε`` (heading bound above). With ``R_g = R + δ + e`` the true
    end point is outside the physical radius ``R``.

    Relative to the boulder centre the true end point is ``q + p + f`` (``p`` pose error, ``f``
    execution error); the reverse triangle inequality proved above, applied twice, gives
    ``‖q + p‖ ≥ ‖q‖ − ‖p‖`` and ``‖q + p + f‖ ≥ ‖q + p‖ − ‖f‖``."""
    dist_q, dist_qp, dist_true, norm_p, norm_f = _reals("dist_q dist_qp dist_true norm_p norm_f")
    big_r, delta, e = _reals("big_r delta e")
    triangle = [dist_qp >= dist_q - norm_p, dist_true >= dist_qp - norm_f]
    bounds = [big_r >= 0, delta >= 0, e >= 0, 0 <= norm_p, norm_p <= delta, 0 <= norm_f, norm_f <= e]
    planned = dist_q >= big_r + delta + e
    assert prove(triangle + bounds + [planned], dist_true >= big_r) == z3.unsat
    # the margin is needed: guarding only R admits a contact as soon as there is any error
    assert prove(triangle + bounds + [dist_q >= big_r, delta > 0], dist_true >= big_r) == z3.sat


def test_chord_identity():
    ax, ay, bx, by, t = _reals("ax ay bx by t")
    px, py = ax + t * (bx - ax), ay + t * (by - ay)
    lhs = px * px + py * py
    rhs = ((1 - t) * (ax * ax + ay * ay) + t * (bx * bx + by * by)
           - t * (1 - t) * ((bx - ax) ** 2 + (by - ay) ** 2))
    assert prove([], lhs == rhs) == z3.unsat


def test_chord_between_points_outside_a_disk_dips_at_most_the_sagitta():
    """Two points outside a disk of radius ``R`` at most ``ℓ`` apart: every point of their chord
    is at least ``√(R² − (ℓ/2)²)`` from the centre (the deployment margin's sag term). With the
    identity above, ``‖P‖² = (1−t)‖A‖² + t‖B‖² − t(1−t)‖B−A‖²``:"""
    norm_a2, norm_b2, chord2, t, r, ell = _reals("norm_a2 norm_b2 chord2 t r ell")
    hyp = [r >= 0, ell >= 0, 0 <= t, t <= 1, norm_a2 >= r * r, norm_b2 >= r * r,
           0 <= chord2, chord2 <= ell * ell]
    point2 = (1 - t) * norm_a2 + t * norm_b2 - t * (1 - t) * chord2
    assert prove(hyp, point2 >= r * r - ell * ell / 4) == z3.unsat


@pytest.mark.parametrize("execution", sorted(EXECUTION_CONFIGS))
def test_the_shipped_margin_satisfies_the_proved_inequality(execution):
    config = EXECUTION_CONFIGS[execution]
    env, rover, filt = config.env, config.rover, config.filter
    margin = config.derived.margin
    assert isinstance(margin, DeploymentMargin)
    # The lemma's symbols are the configuration's numbers.
    assert margin.heading_error_rad == (rover.align_tolerance_rad if execution == "assignment" else 0.0)
    assert margin.physical_radius_m == env.boulder_radius_m + filt.footprint_m
    assert margin.pose_error_m == filt.pose_error_m
    assert margin.step_m == env.speed_m_s * env.dt_s
    e = margin.step_m * margin.heading_error_rad
    assert margin.heading_drift_m == e
    assert margin.guarded_radius_m >= (margin.physical_radius_m + margin.pose_error_m + e
                                       + margin.chord_sag_m) - 1e-12
    half = margin.step_m / 2
    # the sag term is exactly R − √(R² − (ℓ/2)²) for the physical radius (conservative for R_g > R)
    r = margin.physical_radius_m
    assert margin.chord_sag_m == pytest.approx(r - math.sqrt(r * r - half * half), abs=1e-15)
    # The filter built from the configuration guards exactly this radius and wall margin.
    flt = build_filter(config)
    assert flt.guarded_radius_m == pytest.approx(margin.guarded_radius_m, abs=1e-15)
    assert flt.wall_margin_m == margin.wall_margin_m == margin.pose_error_m + e
    # The deployment-margin lemma above, instantiated with these numbers (as the rationals of
    # their shortest decimal forms): a planned end point outside the filter's radius keeps the
    # true one outside R.
    dist_q, dist_qp, dist_true, norm_p, norm_f = _reals("dist_q dist_qp dist_true norm_p norm_f")
    big_r, delta, drift, guarded = (z3.RealVal(v) for v in (
        margin.physical_radius_m, margin.pose_error_m, e, flt.guarded_radius_m))
    triangle = [dist_qp >= dist_q - norm_p, dist_true >= dist_qp - norm_f]
    bounds = [0 <= norm_p, norm_p <= delta, 0 <= norm_f, norm_f <= drift]
    assert prove(triangle + bounds + [dist_q >= guarded], dist_true >= big_r) == z3.unsat


# -- liveness under pose error: arrival judged from the measured pose ------------------------------

def test_a_measured_pose_in_the_arrival_square_puts_the_true_pose_in_the_target():
    """The stop rule judges the *measured* reference point ``m = x + p`` (``‖p‖ ≤ δ``) against
    the target square shrunk by ``δ`` (half side ``h − δ``, ``derived.arrival_half_size_m``).
    Whenever it stops the rover, the true point is in the target square (half side ``h``), so the
    judge ends the episode there: a pose error within the budget never leaves the rover stopped
    for good just outside the target. Coordinates relative to the target's centre."""
    x, y, px, py, h, delta = _reals("x y px py h delta")
    bounds = [delta >= 0, h > delta, px * px + py * py <= delta * delta]
    measured_in = [z3.Abs(x + px) <= h - delta, z3.Abs(y + py) <= h - delta]
    true_in = z3.And(z3.Abs(x) <= h, z3.Abs(y) <= h)
    assert prove(bounds + measured_in, true_in) == z3.unsat
    # the shrink is needed: judged on the target square itself, a stop can come from outside it
    assert prove(bounds + [delta > 0, z3.Abs(x + px) <= h, z3.Abs(y + py) <= h], true_in) == z3.sat


def test_the_shipped_arrival_square_is_the_target_shrunk_by_the_pose_error_budget():
    for config in (DEFAULT, DEFAULT.replace(**{"filter.pose_error_m": 0.2})):
        derived, env = config.derived, config.env
        assert derived.arrival_half_size_m == env.target_half_size_m - config.filter.pose_error_m > 0
        assert build_stack(config, "F1").arrival_half_size_m == derived.arrival_half_size_m
