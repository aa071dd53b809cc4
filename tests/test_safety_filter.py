"""Properties of the CBF-QP safety filter (DESIGN.md §3), for every solver."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.optimize import nnls
from support import ASSIGNMENT, assignment_filter

from marsnav.compose import build_filter
from marsnav.env import EnvConfig, rules, sample_scenario, sample_scenarios
from marsnav.safety import (
    CBFFilter,
    FilterResult,
    SolverError,
    barrier_values,
    constraint_rows,
    normalized_rows,
    residuals,
    satisfies,
)
from marsnav.system import SystemConfig

SOLVERS = ("exact", "osqp", "cvxpy")
FILTERS = {s: assignment_filter(**{"filter.solver": s}) for s in SOLVERS}
"""The filter of the env's 2 m rule (``filter.mode: assignment``), with each back end."""
EXACT = FILTERS["exact"]
CONFIG = EnvConfig()
V = CONFIG.speed_m_s


def cbf_filter(**changes) -> CBFFilter:
    """A filter with the assignment filter's arguments, some changed."""
    return CBFFilter(**{**EXACT.to_dict(), **changes})

seeds = st.integers(min_value=0, max_value=2**32 - 1)
unit = st.floats(min_value=0.0, max_value=1.0)


@st.composite
def nominal_velocities(draw) -> np.ndarray:
    """Any direction at full speed, most of the time; sometimes slower, faster (the filter
    never assumes ‖w_nom‖ = v), zero or along an axis."""
    kind = draw(st.sampled_from(["full", "full", "full", "slow", "fast", "axis", "zero"]))
    if kind == "zero":
        return np.zeros(2)
    if kind == "axis":
        return V * np.array(draw(st.sampled_from([(1, 0), (-1, 0), (0, 1), (0, -1)])), dtype=float)
    angle = draw(st.floats(min_value=-math.pi, max_value=math.pi))
    speed = {"full": V, "slow": draw(st.floats(min_value=0.0, max_value=V)),
             "fast": draw(st.floats(min_value=V, max_value=10 * V))}[kind]
    return speed * np.array([math.cos(angle), math.sin(angle)])


@st.composite
def direct_layouts(draw) -> np.ndarray:
    """1-3 boulders drawn directly, respecting the placement rules (centres in [1, 24]²,
    more than 6.8 m apart)."""
    k = draw(st.integers(min_value=1, max_value=3))
    pts = [np.array([draw(st.floats(1.0, 24.0)), draw(st.floats(1.0, 24.0))]) for _ in range(k)]
    for i in range(k):
        for j in range(i):
            assume(np.linalg.norm(pts[i] - pts[j]) > CONFIG.min_boulder_separation_m)
    return np.array(pts)


@st.composite
def layouts(draw) -> np.ndarray:
    if draw(st.booleans()):
        return sample_scenario(np.random.default_rng(draw(seeds))).boulders
    return draw(direct_layouts())


@st.composite
def safe_states(draw, flt: CBFFilter = EXACT):
    """(position, boulders): anywhere in the safe set, often right at a guarded circle or a wall."""
    boulders = draw(layouts())
    kind = draw(st.sampled_from(["anywhere", "near boulder", "on boundary", "near wall"]))
    radius = flt.barrier_radius_m  # the stated radius plus the filter's 10 nm numerical margin
    if kind == "anywhere":
        position = np.array([draw(st.floats(0.0, 25.0)), draw(st.floats(0.0, 25.0))])
    elif kind in ("near boulder", "on boundary"):
        c = boulders[draw(st.integers(0, len(boulders) - 1))]
        angle = draw(st.floats(-math.pi, math.pi))
        gap = 0.0 if kind == "on boundary" else draw(st.floats(0.0, 2.0))
        position = c + (radius + gap) * np.array([math.cos(angle), math.sin(angle)])
        if kind == "on boundary":
            # rounding may put the point a hair inside: push it out until its own h >= 0
            i = int(np.argmin(np.linalg.norm(boulders - c, axis=1)))
            for _ in range(10):
                if flt.barriers(position, boulders)[i] >= 0:
                    break
                position = c + (position - c) * (1 + 1e-15)
    else:
        along = draw(st.floats(0.0, 25.0))
        depth = flt.barrier_wall_margin_m + draw(st.sampled_from([0.0, 1e-9, draw(st.floats(0.0, 1.5))]))
        side = draw(st.integers(0, 3))
        position = np.array([[depth, along], [25.0 - depth, along], [along, depth], [along, 25.0 - depth]][side])
    assume(np.all(flt.barriers(position, boulders) >= 0))
    return position, boulders


def _kkt_residual(flt: CBFFilter, position, boulders, w_nom, w) -> float:
    """Distance from ``w − w_nom`` to the cone of active constraint normals (0 at a KKT point)."""
    a_hat, b_hat = normalized_rows(position, boulders, flt.guarded_radius_m, flt.gamma, flt.dt_s,
                                   flt.map_size_m, flt.wall_margin_m)
    slack = residuals(a_hat, b_hat, w)
    tight = np.abs(slack) <= 1e-7
    if not np.any(tight):
        return float(np.linalg.norm(w - w_nom))
    _, res = nnls(a_hat[tight].T, w - w_nom)  # w − w_nom = Σ λ_j â_j with λ ≥ 0
    return float(res)


# -- the core properties ------------------------------------------------------------------------

@given(state=safe_states(), w_nom=nominal_velocities(), solver=st.sampled_from(SOLVERS))
def test_filter_keeps_every_constraint_and_the_true_barrier(state, w_nom, solver):
    position, boulders = state
    flt = FILTERS[solver]
    w = flt.filter(position, boulders, w_nom)
    assert w.shape == (2,) and np.all(np.isfinite(w))
    a_hat, b_hat = normalized_rows(position, boulders, flt.guarded_radius_m, flt.gamma, flt.dt_s,
                                   flt.map_size_m, flt.wall_margin_m)
    assert np.all(residuals(a_hat, b_hat, w) >= -1e-8)
    # the true nonlinear barriers after the step: the discrete CBF condition, hence h' >= 0
    h = flt.barriers(position, boulders)
    h_next = flt.barriers(position + w * flt.dt_s, boulders)
    assert np.all(h_next >= (1 - flt.gamma) * h - 1e-8)
    assert np.linalg.norm(w) <= np.linalg.norm(w_nom) + 1e-9
    if solver == "exact" and np.min(h) > 1e-9:
        new = rules.advance(position, w, CONFIG.dt_s)
        assert not rules.hits_boulder(new, boulders, CONFIG)
        assert not rules.out_of_bounds(new, CONFIG)


@given(state=safe_states(), w_nom=nominal_velocities(), solver=st.sampled_from(SOLVERS))
def test_feasible_nominal_comes_back_bit_for_bit(state, w_nom, solver):
    position, boulders = state
    flt = FILTERS[solver]
    a, b = flt.constraints(position, boulders)
    w = flt.filter(position, boulders, w_nom)
    if np.all(satisfies(a, b, w_nom)):
        assert w.tobytes() == w_nom.tobytes()
        assert FILTERS[solver].solve(position, boulders, w_nom).status == "nominal"
    else:
        assert FILTERS[solver].solve(position, boulders, w_nom).status == "corrected"


@given(state=safe_states(), w_nom=nominal_velocities())
def test_solvers_agree_and_satisfy_kkt(state, w_nom):
    position, boulders = state
    results = {s: FILTERS[s].filter(position, boulders, w_nom) for s in SOLVERS}
    for s in ("osqp", "cvxpy"):
        assert np.max(np.abs(results[s] - results["exact"])) <= 1e-6, (s, results)
    for s in SOLVERS:
        assert _kkt_residual(FILTERS[s], position, boulders, w_nom, results[s]) <= 1e-6, s


@given(seed=seeds, n=st.integers(1, 40), near=unit)
def test_batch_equals_loop_of_single_problems(seed, n, near):
    rng = np.random.default_rng(seed)
    batch = sample_scenarios(rng, n)
    angle = rng.uniform(-np.pi, np.pi, n)
    # a share `near` of the rovers sits 0-1.5 m outside the first boulder's guarded circle
    pos = np.where((rng.uniform(size=n) < near)[:, None],
                   batch.boulders[:, 0] + (2.0 + rng.uniform(0, 1.5, n))[:, None]
                   * np.stack([np.cos(angle), np.sin(angle)], axis=1),
                   rng.uniform(0, 25, (n, 2)))
    heading = rng.uniform(-np.pi, np.pi, n)
    w_nom = V * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    for solver in ("exact", "osqp"):
        flt = FILTERS[solver]
        together = flt.filter(pos, batch.boulders, w_nom)
        alone = np.array([flt.filter(pos[i], batch.boulders[i], w_nom[i]) for i in range(n)])
        assert together.shape == (n, 2)
        if solver == "exact":
            assert together.tobytes() == alone.tobytes()  # the same arithmetic, bit for bit
        else:
            assert np.allclose(together, alone, rtol=0, atol=1e-7)  # warm starts differ
    result = EXACT.solve(pos, batch.boulders, w_nom)
    assert result.velocity.shape == (n, 2) and result.status.shape == (n,)
    assert result.active.shape == (n, batch.boulders.shape[1] + 4)
    singles = [EXACT.solve(pos[i], batch.boulders[i], w_nom[i]) for i in range(n)]
    assert [s.status for s in singles] == result.status.tolist()
    assert np.array_equal(np.array([s.active for s in singles]), result.active)


def test_fused_nominal_check_matches_the_public_rows():
    """The batched filter tests feasibility without building the rows; it must agree with
    constraint_rows + satisfies exactly (also on the boundary, where rounding decides)."""
    rng = np.random.default_rng(7)
    batch = sample_scenarios(rng, 2000)
    angle = rng.uniform(-np.pi, np.pi, 2000)
    pos = batch.boulders[:, 0] + 2.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    pos = np.clip(pos, 0.0, 25.0)
    tangent = 0.5 * np.stack([-np.sin(angle), np.cos(angle)], axis=1)  # on the row's boundary
    for w_nom in (tangent, 0.5 * rng.normal(size=(2000, 2))):
        a, b = EXACT.constraints(pos, batch.boulders)
        expected = np.all(satisfies(a, b, w_nom), axis=1) & ~np.any(EXACT.barriers(pos, batch.boulders) < 0, axis=1)
        result = EXACT.solve(pos, batch.boulders, w_nom)
        assert np.array_equal(result.status == "nominal", expected)


# -- corrections are really minimal ---------------------------------------------------------------

def test_head_on_approach_is_braked_exactly_to_the_cbf_rate():
    boulders = np.array([[10.0, 10.0]])
    position = np.array([7.5, 10.0])  # 2.5 m from the centre, h = 2.25
    w = EXACT.filter(position, boulders, np.array([0.5, 0.0]))
    # 2Δt·pᵀw = −γh ⇒ w_x = γh / (2Δt·2.5) = 0.225
    assert w == pytest.approx([0.225, 0.0], abs=1e-8)  # 1e-8: the 10 nm numerical margin
    result = EXACT.solve(position, boulders, np.array([0.5, 0.0]))
    assert result.status == "corrected" and result.active.tolist() == [True, False, False, False, False]
    assert result.correction_norm == pytest.approx(0.275, abs=1e-8)
    assert result.intervened


def test_corner_uses_two_walls():
    w = EXACT.filter(np.array([0.1, 0.2]), np.array([[12.0, 12.0]]), np.array([-0.4, -0.3]))
    assert w == pytest.approx([-0.05, -0.1])  # each wall allows γ·h/Δt towards it
    result = EXACT.solve(np.array([0.1, 0.2]), np.array([[12.0, 12.0]]), np.array([-0.4, -0.3]))
    assert result.active.tolist() == [False, True, False, True, False]


def test_the_numerical_margin_stops_creeping_at_the_boundary():
    """Held against a constraint, ``h`` halves every step; without a margin it reaches the
    rounding error of the position after ~50 steps and one rounding reads as a collision (found
    by a 100,000-episode campaign). The filter's barriers sit 10 nm further out."""
    boulders = np.array([[10.0, 10.0]])
    position = np.array([7.0, 10.0])
    for _ in range(200):
        position = position + EXACT.filter(position, boulders, np.array([0.5, 0.0]))
        assert not rules.hits_boulder(position, boulders, CONFIG)
    assert 10.0 - position[0] - 2.0 == pytest.approx(1e-8, rel=1e-3)
    for _ in range(200):
        position = position + EXACT.filter(position, boulders, np.array([0.0, -0.5]))
    assert position[1] >= 1e-8 * (1 - 1e-3) and not rules.out_of_bounds(position, CONFIG)


def test_walls_only_and_custom_parameters():
    flt = CBFFilter(boulder_radius_m=0.5, clearance_m=0.25, gamma=1.0, wall_margin_m=2.0,
                    map_size_m=10.0, dt_s=0.5, speed_m_s=1.0)
    assert flt.guarded_radius_m == 0.75
    w = flt.filter(np.array([3.0, 5.0]), np.zeros((0, 2)), np.array([-4.0, 0.0]))
    assert w == pytest.approx([-2.0, 0.0])  # γ = 1: reach the margin exactly in Δt = 0.5 s
    assert flt.barriers(np.array([3.0, 5.0]), np.zeros((0, 2))) == pytest.approx([1.0, 5.0, 3.0, 3.0], abs=1e-7)


# -- outside the safe set -----------------------------------------------------------------------

@given(seed=seeds, depth=st.floats(min_value=1e-6, max_value=1.9), angle=st.floats(-math.pi, math.pi),
       w_nom=nominal_velocities(), solver=st.sampled_from(SOLVERS))
def test_outside_the_safe_set_the_filter_recovers_at_full_speed(seed, depth, angle, w_nom, solver):
    boulders = sample_scenario(np.random.default_rng(seed)).boulders
    c = boulders[0]
    direction = np.array([math.cos(angle), math.sin(angle)])
    position = c + (EXACT.guarded_radius_m - depth) * direction
    h = EXACT.barriers(position, boulders)
    assume(np.all(h[1:] > 1.0))  # only this boulder is violated, nothing else is near
    result = FILTERS[solver].solve(position, boulders, w_nom)
    w = result.velocity
    assert result.outside_safe_set and result.status == "recovery" and result.active[0]
    assert np.all(np.isfinite(w)) and np.linalg.norm(w) <= V + 1e-9
    # steepest ascent of h at ‖w‖ ≤ v: straight away from the centre at full speed
    assert w == pytest.approx(V * direction, abs=1e-6)
    assert EXACT.barriers(position + w, boulders)[0] > h[0]
    assert np.allclose(FILTERS[solver].filter(position, boulders, w_nom), w)


def test_recovery_keeps_the_constraints_that_still_hold():
    # inside a guarded disk that reaches over the wall: running straight away would leave the map
    boulders = np.array([[1.0, 12.0]])
    position = np.array([0.1, 12.0])
    for solver in SOLVERS:
        result = FILTERS[solver].solve(position, boulders, np.array([0.5, 0.0]))
        w = result.velocity
        assert result.outside_safe_set and np.linalg.norm(w) <= V + 1e-9
        assert w[0] >= -EXACT.gamma * 0.1 - 1e-8  # the wall row x ≥ 0 still holds
        assert np.all(np.isfinite(w))


def test_recovery_from_the_exact_centre_is_finite():
    for solver in SOLVERS:
        result = FILTERS[solver].solve(np.array([10.0, 10.0]), np.array([[10.0, 10.0]]), np.zeros(2))
        assert np.all(np.isfinite(result.velocity)) and result.outside_safe_set
        assert np.linalg.norm(result.velocity) == pytest.approx(V)


def test_recovery_outside_a_wall_margin():
    flt = cbf_filter(wall_margin_m=1.5)
    result = flt.solve(np.array([1.0, 12.0]), np.array([[20.0, 20.0]]), np.array([-0.5, 0.0]))
    assert result.outside_safe_set and result.velocity == pytest.approx([0.5, 0.0])
    assert result.barrier[1] == pytest.approx(-0.5)


# -- configuration ------------------------------------------------------------------------------

def test_to_dict_round_trips_through_json():
    flt = cbf_filter(boulder_radius_m=1.5, clearance_m=0.5, gamma=0.3, wall_margin_m=0.2, solver="osqp")
    data = json.loads(json.dumps(flt.to_dict()))
    rebuilt = CBFFilter(**data)
    assert rebuilt == flt and rebuilt.to_dict() == flt.to_dict() and rebuilt.solver == "osqp"
    assert "gamma=0.3" in repr(flt)


def test_the_assignment_filter_is_built_from_the_env_config():
    env = EnvConfig(boulder_radius_m=1.5, clearance_m=0.5, speed_m_s=0.3, dt_s=0.5, map_size_m=30.0)
    flt = build_filter(SystemConfig(env=env).replace(**{"filter.mode": "assignment", "filter.gamma": 0.25}))
    assert (flt.guarded_radius_m, flt.speed_m_s, flt.dt_s, flt.map_size_m, flt.gamma) == (2.0, 0.3, 0.5, 30.0, 0.25)
    assert (flt.boulder_radius_m, flt.wall_margin_m) == (1.5, 0.0)
    # The defaults: the assignment's rule exactly (what CBFFilter() used to be).
    assert build_filter(ASSIGNMENT) == CBFFilter(boulder_radius_m=1.0, clearance_m=1.0, gamma=0.5,
                                                 wall_margin_m=0.0, map_size_m=25.0, dt_s=1.0,
                                                 speed_m_s=0.5)


@pytest.mark.parametrize("kwargs, words", [
    ({"gamma": 0.0}, "gamma"), ({"gamma": 1.5}, "(0, 1]"), ({"gamma": -0.1}, "gamma"),
    ({"gamma": float("nan")}, "finite"), ({"gamma": True}, "real number"),
    ({"boulder_radius_m": -1.0}, "boulder_radius_m"), ({"clearance_m": -0.1}, ">= 0"),
    ({"wall_margin_m": -1.0}, "wall_margin_m"), ({"wall_margin_m": 13.0}, "no room"),
    ({"dt_s": 0.0}, "dt_s"), ({"speed_m_s": -0.5}, "speed_m_s"), ({"map_size_m": float("inf")}, "finite"),
    ({"solver": "gurobi"}, "exact"), ({"clearance_m": "1"}, "real number"),
])
def test_bad_parameters_are_refused_with_a_reason(kwargs, words):
    with pytest.raises(ValueError, match=None) as error:
        cbf_filter(**kwargs)
    assert words in str(error.value)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("position, boulders, w_nom, words", [
    ([1.0, 2.0, 3.0], [[5.0, 5.0]], [0.5, 0.0], "expects one problem"),
    ([1.0, 2.0], [5.0, 5.0], [0.5, 0.0], "expects one problem"),
    ([[1.0, 2.0]], [[5.0, 5.0]], [[0.5, 0.0]], "expects one problem"),
    ([[1.0, 2.0]], [[[5.0, 5.0]]], [[0.5, 0.0], [0.5, 0.0]], "expects one problem"),
    ([np.nan, 2.0], [[5.0, 5.0]], [0.5, 0.0], "position must be finite"),
    ([1.0, 2.0], [[5.0, np.inf]], [0.5, 0.0], "boulders must be finite"),
    ([1.0, 2.0], [[5.0, 5.0]], [np.nan, 0.0], "w_nom must be finite"),
    ([1.0, 2.0], [[5.0, 5.0]], ["a", 0.0], "numeric"),
])
def test_bad_inputs_are_refused_with_a_reason(solver, position, boulders, w_nom, words):
    flt = FILTERS[solver]
    for call in (flt.filter, flt.solve):
        with pytest.raises(ValueError) as error:
            call(np.asarray(position, dtype=object) if words == "numeric" else np.asarray(position),
                 np.asarray(boulders), np.asarray(w_nom, dtype=object) if words == "numeric" else np.asarray(w_nom))
        assert words in str(error.value)


def test_lists_and_empty_batches_are_accepted():
    w = EXACT.filter([7.5, 10.0], [[10.0, 10.0]], [0.5, 0.0])
    assert isinstance(w, np.ndarray) and w == pytest.approx([0.225, 0.0])
    empty = EXACT.filter(np.zeros((0, 2)), np.zeros((0, 6, 2)), np.zeros((0, 2)))
    assert empty.shape == (0, 2)
    result = EXACT.solve(np.zeros((0, 2)), np.zeros((0, 6, 2)), np.zeros((0, 2)))
    assert isinstance(result, FilterResult) and result.velocity.shape == (0, 2)


def test_barrier_and_row_functions_broadcast():
    pos = np.array([[3.0, 4.0], [12.0, 12.0]])
    boulders = np.array([[[0.0, 0.0]], [[12.0, 14.0]]])
    h = barrier_values(pos, boulders, 2.0, 25.0)
    assert h.tolist() == [[21.0, 3.0, 22.0, 4.0, 21.0], [0.0, 12.0, 13.0, 12.0, 13.0]]
    a, b = constraint_rows(pos, boulders, 2.0, 0.5, 1.0, 25.0)
    assert a.shape == (2, 5, 2) and b.shape == (2, 5)
    assert a[0, 0].tolist() == [6.0, 8.0] and b[0, 0] == -10.5
    assert a[0, 1:].tolist() == [[1, 0], [-1, 0], [0, 1], [0, -1]]
    a_hat, b_hat = normalized_rows(pos, boulders, 2.0, 0.5, 1.0, 25.0)
    assert np.allclose(np.linalg.norm(a_hat, axis=-1), 1.0)
    assert np.allclose(b_hat * np.linalg.norm(a, axis=-1), b)


def test_a_back_end_failure_is_reported_never_used(monkeypatch):
    flt = cbf_filter(solver="osqp")

    def failing(a_hat, b_hat, target):
        n = len(target)
        return np.full((n, 2), np.nan), np.zeros(n, dtype=bool), ["maximum iterations reached"] * n

    monkeypatch.setattr(flt._backend, "solve", failing)
    position, boulders, w_nom = np.array([7.5, 10.0]), np.array([[10.0, 10.0]]), np.array([0.5, 0.0])
    result = flt.solve(position, boulders, w_nom)
    assert result.status == "failed: osqp maximum iterations reached" and not result.ok
    assert result.velocity.tolist() == [0.0, 0.0]  # w = 0 is safe inside the safe set
    with pytest.raises(SolverError, match="maximum iterations"):
        flt.filter(position, boulders, w_nom)
    # a feasible nominal never reaches the back end
    assert flt.filter(position, boulders, np.array([-0.5, 0.0])).tolist() == [-0.5, 0.0]
