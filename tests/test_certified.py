"""Certified execution: the guarantee covers the motion the rover really executes.

Under ``rover.execution: certified`` the rover drives along its heading ``ĥ`` at the largest
speed ``s*`` for which every CBF row holds for ``s*·ĥ`` (or turns in place). Proofs (z3, over
every real value) and properties (hypothesis, through the real filter, controller and plant):

* the one-dimensional bound ``s*`` satisfies every row it is computed from;
* the executed displacement ``s*·ĥ·Δt`` keeps every barrier's discrete CBF condition, so the
  safe set is forward invariant for every policy output and every heading;
* with that, the deployment margin needs no heading-error term: pose error and chord sag suffice;
* the rule itself: aligned within the tolerance and fast enough ⇒ drive at ``s*``; else turn.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from support import ASSIGNMENT_EXECUTION, config, prove

from marsnav.compose import build_filter, build_stack, rollout
from marsnav.env import sample_scenarios
from marsnav.env.observation import ASSIGNMENT_OBSERVATION
from marsnav.interfaces import Command
from marsnav.loop.plants import UnicyclePlant
from marsnav.safety import barriers, largest_speed_along
from marsnav.system import SystemConfig

z3 = pytest.importorskip("z3")

CERTIFIED = config(**{"rover.execution": "certified", "rover.align_tolerance_deg": 15.0})


# -- z3: the speed bound and the executed step ---------------------------------------------------

def test_speed_bound_of_one_row_satisfies_the_row():
    """For a row ``aᵀw ≥ b`` with ``b ≤ 0`` (inside the safe set) and a heading with
    ``aᵀĥ < 0``: every ``0 ≤ s ≤ b/(aᵀĥ)`` satisfies ``aᵀ(s·ĥ) ≥ b``; with ``aᵀĥ ≥ 0`` every
    ``s ≥ 0`` does. Together: the smallest upper bound over the rows satisfies all of them."""
    ah, b, s = z3.Reals("ah b s")
    bounded = [ah < 0, b <= 0, s >= 0, s * ah >= b]  # s ≤ b/ah, written without division
    assert prove(bounded, ah * s >= b) == z3.unsat
    assert prove([ah >= 0, b <= 0, s >= 0], ah * s >= b) == z3.unsat
    assert prove([ah < 0, b <= 0, s >= 0], ah * s >= b) == z3.sat  # the bound is needed


def test_executed_step_along_the_heading_keeps_the_discrete_cbf_condition():
    """``2Δt·pᵀ(s·ĥ) ≥ −γh`` ⇒ ``h(x + s·ĥ·Δt) ≥ (1 − γ)·h(x)`` for every unit heading, speed,
    offset ``p = x − c``, radius, rate and step: the one-step lemma holds for the executed
    motion, not only for the commanded velocity.

    Proved in two lemmas, each checked by z3: (1) the one-step lemma for every velocity ``w``,
    ``2Δt·pᵀw ≥ −γh ⇒ h(x + wΔt) ≥ (1 − γ)·h(x)``; (2) its instance at ``w = s·ĥ``, true for
    every value since (1) holds for every ``w``, with the theorem's hypotheses gives its claim.
    Asked directly, z3 searches the heading circle ``ĥ`` for seconds; (1) does not mention it."""
    px, py, hx, hy, s, r, gamma, dt = z3.Reals("px py hx hy s r gamma dt")
    h = px * px + py * py - r * r
    h_next = (px + s * hx * dt) ** 2 + (py + s * hy * dt) ** 2 - r * r
    base = [dt > 0, gamma > 0, gamma <= 1, r >= 0, hx * hx + hy * hy == 1, s >= 0]
    row = 2 * dt * (px * s * hx + py * s * hy) >= -gamma * h
    wx, wy = z3.Reals("wx wy")
    one_step = z3.Implies(z3.And(dt > 0, gamma > 0, gamma <= 1, r >= 0,
                                 2 * dt * (px * wx + py * wy) >= -gamma * h),
                          (px + wx * dt) ** 2 + (py + wy * dt) ** 2 - r * r >= (1 - gamma) * h)
    assert prove([], one_step) == z3.unsat  # (1): valid, so every instance of it holds
    # (2): the instance's polynomials are the theorem's, so z3 closes it without a search.
    executed = z3.substitute(one_step, (wx, s * hx), (wy, s * hy))
    assert prove(base + [row, executed], h_next >= (1 - gamma) * h) == z3.unsat
    assert prove(base, h_next >= (1 - gamma) * h) == z3.sat  # without the row it fails
    # Invariance follows linearly: h' ≥ (1 − γ)h and h ≥ 0 with γ ≤ 1 give h' ≥ 0.
    big_h, big_h_next = z3.Reals("H H_next")
    assert prove([gamma > 0, gamma <= 1, big_h >= 0, big_h_next >= (1 - gamma) * big_h],
                 big_h_next >= 0) == z3.unsat


def test_certified_margin_needs_no_heading_term():
    """The true start lies within ``δ`` of the measured one and the rover moves by exactly the
    certified displacement ``d``; if the measured end point is at least ``R_g = ρ + δ`` from the
    centre, the true end point is at least ``ρ`` away (triangle inequality: ``‖e‖ ≤ δ``).

    Proved in two lemmas, each checked by z3: (1) the claim for every measured end point ``q``
    (``‖q‖ ≥ ρ + δ`` and ``‖e‖ ≤ δ`` ⇒ ``‖q + e‖ ≥ ρ``); (2) its instance at ``q = m + d``, true
    for every value since (1) holds for every ``q``, with the theorem's hypotheses gives its
    claim. Asked directly, z3 searches ``m`` and ``d`` apart for seconds; only their sum matters."""
    mx, my, ex, ey, dx, dy, rho, delta = z3.Reals("mx my ex ey dx dy rho delta")
    measured_end_sq = (mx + dx) ** 2 + (my + dy) ** 2
    true_end_sq = (mx + ex + dx) ** 2 + (my + ey + dy) ** 2
    base = [rho >= 0, delta >= 0, ex * ex + ey * ey <= delta * delta,
            measured_end_sq >= (rho + delta) ** 2]
    qx, qy = z3.Reals("qx qy")
    end_point = z3.Implies(z3.And(rho >= 0, delta >= 0, ex * ex + ey * ey <= delta * delta,
                                  qx ** 2 + qy ** 2 >= (rho + delta) ** 2),
                           (qx + ex) ** 2 + (qy + ey) ** 2 >= rho * rho)
    assert prove([], end_point) == z3.unsat  # (1): valid, so every instance of it holds
    # (2): the instance's polynomials are the theorem's, so z3 closes it without a search.
    at_measured_end = z3.substitute(end_point, (qx, mx + dx), (qy, my + dy))
    assert prove(base + [at_measured_end], true_end_sq >= rho * rho) == z3.unsat
    # the δ is needed: guarding only ρ admits a contact as soon as there is any pose error
    assert prove(base[:3] + [delta > 0, measured_end_sq >= rho * rho],
                 true_end_sq >= rho * rho) == z3.sat


def test_derived_margin_of_certified_execution_is_pose_error_and_sag():
    assignment = ASSIGNMENT_EXECUTION
    certified = CERTIFIED
    m_a, m_c = assignment.derived.margin, certified.derived.margin
    assert m_c.heading_error_rad == 0.0 and m_c.heading_drift_m == 0.0
    assert m_c.boulder_margin_m == pytest.approx(m_c.pose_error_m + m_c.chord_sag_m, abs=0)
    assert m_c.wall_margin_m == m_c.pose_error_m
    assert m_a.heading_error_rad == pytest.approx(math.radians(assignment.rover.align_tolerance_deg))
    assert certified.derived.guarded_radius_m < assignment.derived.guarded_radius_m


# -- hypothesis: the real bound, filter, controller and plant ---------------------------------------

finite = st.floats(-30.0, 30.0, allow_nan=False)


@given(st.lists(st.tuples(finite, finite, st.floats(-20.0, 0.0)), min_size=1, max_size=10),
       st.floats(-math.pi, math.pi), st.floats(0.01, 2.0))
def test_largest_speed_along_satisfies_every_row_exactly(rows, angle, top_speed):
    a = np.array([[ax, ay] for ax, ay, _ in rows])
    b = np.array([bb for _, _, bb in rows])
    heading = np.array([math.cos(angle), math.sin(angle)])
    s = float(largest_speed_along(a, b, heading, top_speed))
    assert 0.0 <= s <= top_speed
    assert np.all(barriers.satisfies(a, b, s * heading))  # no tolerance: the very check the filter uses
    # And it is the largest: a little faster breaks a row or the speed cap.
    faster = min(top_speed, s * (1 + 1e-6) + 1e-9)
    if faster > s and faster < top_speed:
        assert not np.all(barriers.satisfies(a, b, faster * heading))


def _safe_states(n: int, seed: int, cfg: SystemConfig):
    """Rovers placed anywhere in the safe set of the configuration's filter, random headings."""
    rng = np.random.default_rng(seed)
    scenarios = sample_scenarios(rng, n, cfg.env)
    f = build_filter(cfg)
    position = rng.uniform(0.0, cfg.env.map_size_m, size=(n, 2))
    inside = np.all(f.barriers(position, scenarios.boulders) >= 0, axis=1)
    return scenarios, position[inside], scenarios.boulders[inside], rng.uniform(-math.pi, math.pi, inside.sum()), rng


@pytest.mark.parametrize("tolerance_deg", [1.0, 15.0, 45.0])
def test_executed_motion_keeps_every_barrier_for_any_policy_output(tolerance_deg):
    """Through the real stack and the F1 plant: from any safe state, any heading and any policy
    output, the executed cycle (drive at the certified speed, or turn) ends with every barrier at
    least ``(1 − γ)`` of what it was, so the safe set is invariant."""
    cfg = config(**{"rover.execution": "certified", "rover.align_tolerance_deg": tolerance_deg})
    scenarios, position, boulders, yaw, rng = _safe_states(4000, 7, cfg)
    n = len(position)
    action = rng.normal(size=(n, 2))
    stack = build_stack(cfg, "F1")
    decision = stack.decide(action, position, yaw, boulders, scenarios.target[: n])
    plant = UnicyclePlant(n, cfg.env.dt_s)
    rows = np.arange(n)
    plant.position[:], plant.yaw[:] = position, yaw
    plant.apply(rows, decision.command)
    plant.advance(rows)
    new_position, _ = plant.pose(rows)
    f = stack.safety_filter
    h_old = f.barriers(position, boulders)
    h_new = f.barriers(new_position, boulders)
    assert np.all(h_new >= (1 - f.gamma) * h_old - 1e-9 * (1 + np.abs(h_old)))
    assert np.all(h_new >= 0)
    # Never both turning and driving, never beyond the limits.
    linear, angular = decision.command.linear_m_s, decision.command.angular_rad_s
    assert not np.any((linear != 0) & (angular != 0))
    assert np.all(linear <= cfg.env.speed_m_s) and np.all(linear >= 0)
    assert np.all(np.abs(angular) <= cfg.derived.max_turn_rate_rad_s + 1e-15)


def test_certified_rule_drives_when_aligned_and_turns_otherwise():
    cfg = CERTIFIED
    stack = build_stack(cfg, "F1")
    tol = cfg.derived.align_tolerance_rad
    far_boulders = np.array([[[20.0, 20.0]] * cfg.env.num_boulders])
    position = np.array([[5.0, 5.0]])
    for off, drives in ((0.5 * tol, True), (1.5 * tol, False)):
        action = np.array([[math.cos(off), math.sin(off)]])
        d = stack.decide(action, position, np.array([0.0]), far_boulders, np.array([[20.0, 5.0]]))
        if drives:  # free space: the certified speed is the top speed, along the heading
            assert d.command.linear_m_s[0] == pytest.approx(cfg.env.speed_m_s)
            assert d.command.angular_rad_s[0] == 0.0
        else:
            assert d.command.linear_m_s[0] == 0.0
            assert d.command.angular_rad_s[0] == pytest.approx(min(off, cfg.derived.max_turn_rate_rad_s))


def test_certified_rule_turns_when_the_heading_points_into_a_boulder():
    """Aligned within the tolerance but the certified speed along the heading is far below
    ``‖w*‖`` (the heading points into the guarded disk, ``w*`` slides past it): turn towards
    ``w*`` instead of crawling."""
    cfg = CERTIFIED
    stack = build_stack(cfg, "F1")
    radius = cfg.derived.guarded_radius_m
    boulder = np.array([10.0, 10.0])
    position = boulder - np.array([radius + 0.05, 0.0])  # just outside, facing the centre
    boulders = np.array([np.vstack([boulder, [[24.0, 24.0]] * (cfg.env.num_boulders - 1)])])
    off = 0.8 * cfg.derived.align_tolerance_rad
    action = np.array([[math.cos(off), math.sin(off)]])
    d = stack.decide(action, position[None], np.array([0.0]), boulders, np.array([[20.0, 20.0]]))
    heading = np.array([[1.0, 0.0]])
    certified = stack.safety_filter.certified_speed(position[None], boulders, heading)[0]
    speed = float(np.hypot(*d.velocity[0]))
    assert certified < cfg.rover.min_speed_fraction * speed
    assert d.command.linear_m_s[0] == 0.0 and d.command.angular_rad_s[0] != 0.0


def test_certified_f1_campaign_has_no_collision_and_keeps_the_guarded_radius():
    """A thousand straight-line episodes at F1 under certified execution: no collision, and the
    reference point never enters the filter's guarded disk along the path (the chord sag is in
    the margin, so the segment clearance stays above the physical radius)."""
    cfg = CERTIFIED
    scenarios = sample_scenarios(np.random.default_rng(3), 1000, cfg.env)

    class StraightAtTarget:
        observation_names = ASSIGNMENT_OBSERVATION

        def act(self, obs):
            return obs[:, 2:4] - obs[:, 0:2]

    batch = rollout("F1", StraightAtTarget(), scenarios, cfg)
    counts = batch.counts()
    assert counts["collision"] == 0 and counts["out_of_bounds"] == 0
    physical = cfg.derived.margin.physical_radius_m - cfg.env.boulder_radius_m
    assert batch.min_segment_clearance_m.min() >= physical + cfg.filter.pose_error_m - 1e-9
    assert counts["reached_target"] >= 990


def test_command_of_a_turn_leaves_the_position_bit_for_bit():
    plant = UnicyclePlant(1, 1.0)
    plant.position[0] = (3.3, 4.4)
    rows = np.array([0])
    plant.apply(rows, Command(None, np.array([0.0]), np.array([0.1])))
    plant.advance(rows)
    assert plant.position[0].tolist() == [3.3, 4.4]
