"""Control barrier functions of the rover and their linear CBF constraint rows (docs/ARCHITECTURE.md, "Safety").

Pure, typed, batched functions: ``position`` has shape ``(..., 2)`` and ``boulders`` shape
``(..., k, 2)`` with the same leading axes (one problem: ``(2,)`` and ``(k, 2)``; a batch:
``(N, 2)`` and ``(N, k, 2)``). Metres, seconds, metres per second.

Barriers (``h ≥ 0`` is the safe set):

* boulder ``i``: ``h_i(x) = ‖x − c_i‖² − R²`` (m²), ``R`` = boulder radius + clearance;
* walls, in the order :data:`WALL_NAMES`: the signed distance to the wall minus the margin ``m``
  (m): ``x − m``, ``(L − m) − x``, ``y − m``, ``(L − m) − y``.

Discrete-time CBF condition (Agrawal & Sreenath 2017) for a velocity ``w`` held for ``Δt``:
``h(x + wΔt) ≥ (1 − γ)·h(x)``. Since ``h_i(x + wΔt) = h_i(x) + 2Δt·pᵀw + Δt²‖w‖²`` with
``p = x − c_i``, the row ``a = 2Δt·p``, ``b = −γ·h_i(x)`` (``aᵀw ≥ b``) is sufficient; for a wall
the condition is linear already and the row is exact: ``a = ±Δt·e``, ``b = −γ·h``.

Every constraint is written ``aᵀw ≥ b`` and :func:`satisfies` evaluates it with one fixed
expression, so that the filter's "is the nominal feasible?" test and the tests' check are the
very same floating-point computation (a feasible nominal must come back bit for bit).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

WALL_NAMES: tuple[str, ...] = ("x_min", "x_max", "y_min", "y_max")
"""Order of the four wall barriers (and their rows) after the boulders'."""

# A boulder row's normal is p/‖p‖; with the rover exactly on a centre any direction restores the
# barrier equally well, so the normal falls back to +x (the same convention as nearest_obstacle)
# and the length is floored to keep every number finite.
_MIN_OFFSET_M = 1e-12
WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
"""Inward unit normal of each wall, in the order :data:`WALL_NAMES` (:func:`wall_barrier` is
``WALL_NORMALS · x`` minus each wall's offset)."""


def _as_problem(position: ArrayLike, boulders: ArrayLike) -> tuple[FloatArray, FloatArray]:
    position = np.asarray(position, dtype=np.float64)
    boulders = np.asarray(boulders, dtype=np.float64)
    if boulders.size == 0 and boulders.ndim >= 1 and boulders.shape[-1] != 2:
        boulders = boulders.reshape(position.shape[:-1] + (0, 2))
    if (position.shape[-1:] != (2,) or boulders.ndim != position.ndim + 1
            or boulders.shape[-1] != 2 or boulders.shape[:-2] != position.shape[:-1]):
        raise ValueError(
            "expected position (2,) with boulders (k, 2), or position (N, 2) with boulders "
            f"(N, k, 2); got {position.shape} and {boulders.shape}"
        )
    return position, boulders


def boulder_barrier(position: ArrayLike, boulders: ArrayLike, guarded_radius_m: float) -> FloatArray:
    """``h_i = ‖x − c_i‖² − R²`` in m², shape ``(..., k)``; ``≥ 0`` outside the guarded disk."""
    position, boulders = _as_problem(position, boulders)
    p = position[..., None, :] - boulders
    return (p[..., 0] * p[..., 0] + p[..., 1] * p[..., 1]) - guarded_radius_m * guarded_radius_m


def wall_barrier(position: ArrayLike, map_size_m: float, wall_margin_m: float = 0.0) -> FloatArray:
    """Signed distance to each wall minus the margin (m), shape ``(..., 4)``, order :data:`WALL_NAMES`."""
    position = np.asarray(position, dtype=np.float64)
    if position.shape[-1:] != (2,):
        raise ValueError(f"position must have a last axis of length 2, got shape {position.shape}")
    far = map_size_m - wall_margin_m
    x, y = position[..., 0], position[..., 1]
    return np.stack([x - wall_margin_m, far - x, y - wall_margin_m, far - y], axis=-1)


def barrier_values(position: ArrayLike, boulders: ArrayLike, guarded_radius_m: float,
                   map_size_m: float, wall_margin_m: float = 0.0) -> FloatArray:
    """All barriers, boulders first then walls: shape ``(..., k + 4)`` (m² for boulders, m for walls)."""
    return np.concatenate([boulder_barrier(position, boulders, guarded_radius_m),
                           wall_barrier(position, map_size_m, wall_margin_m)], axis=-1)


def boulder_constraints(position: ArrayLike, boulders: ArrayLike, guarded_radius_m: float,
                        gamma: float, dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Rows ``a = 2Δt·(x − c_i)`` (shape ``(..., k, 2)``) and ``b = −γ·h_i`` (``(..., k)``) of the
    sufficient linear CBF condition ``aᵀw ≥ b`` (units m·s and m², ``w`` in m/s)."""
    position, boulders = _as_problem(position, boulders)
    p = position[..., None, :] - boulders
    h = (p[..., 0] * p[..., 0] + p[..., 1] * p[..., 1]) - guarded_radius_m * guarded_radius_m
    return (2.0 * dt_s) * p, -gamma * h


def wall_constraints(position: ArrayLike, map_size_m: float, wall_margin_m: float, gamma: float,
                     dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Rows of the exact wall CBF condition: ``a`` shape ``(..., 4, 2)`` (s), ``b`` ``(..., 4)`` (m)."""
    h = wall_barrier(position, map_size_m, wall_margin_m)
    a = np.broadcast_to(dt_s * WALL_NORMALS, h.shape + (2,)).copy()
    return a, -gamma * h


def constraint_rows(position: ArrayLike, boulders: ArrayLike, guarded_radius_m: float, gamma: float,
                    dt_s: float, map_size_m: float, wall_margin_m: float = 0.0
                    ) -> tuple[FloatArray, FloatArray]:
    """Every CBF row, boulders then walls: ``a`` ``(..., k + 4, 2)``, ``b`` ``(..., k + 4)``."""
    a_b, b_b = boulder_constraints(position, boulders, guarded_radius_m, gamma, dt_s)
    a_w, b_w = wall_constraints(position, map_size_m, wall_margin_m, gamma, dt_s)
    return np.concatenate([a_b, a_w], axis=-2), np.concatenate([b_b, b_w], axis=-1)


def normalized_rows(position: ArrayLike, boulders: ArrayLike, guarded_radius_m: float, gamma: float,
                    dt_s: float, map_size_m: float, wall_margin_m: float = 0.0
                    ) -> tuple[FloatArray, FloatArray]:
    """The same half-planes with unit normals: ``â = a/‖a‖`` (``(..., k + 4, 2)``) and
    ``b̂ = b/‖a‖`` in m/s (``(..., k + 4)``), so that residuals are velocities and one tolerance
    fits every row. The solvers work on these."""
    position, boulders = _as_problem(position, boulders)
    p = position[..., None, :] - boulders
    norm2 = p[..., 0] * p[..., 0] + p[..., 1] * p[..., 1]
    h = norm2 - guarded_radius_m * guarded_radius_m
    norm = np.sqrt(norm2)
    degenerate = norm < _MIN_OFFSET_M
    norm = np.where(degenerate, _MIN_OFFSET_M, norm)
    a_hat = p / norm[..., None]
    a_hat[..., 0] = np.where(degenerate, 1.0, a_hat[..., 0])
    a_hat[..., 1] = np.where(degenerate, 0.0, a_hat[..., 1])
    b_hat = (-gamma * h) / ((2.0 * dt_s) * norm)
    # Wall rows divided by their norm Δt: exactly the unit normals and (−γh)/Δt.
    h_w = wall_barrier(position, map_size_m, wall_margin_m)
    a_w = np.broadcast_to(WALL_NORMALS, h_w.shape + (2,))
    return (np.concatenate([a_hat, a_w], axis=-2),
            np.concatenate([b_hat, (-gamma * h_w) / dt_s], axis=-1))


def satisfies(a: ArrayLike, b: ArrayLike, w: ArrayLike) -> NDArray[np.bool_]:
    """Which rows ``aᵀw ≥ b`` hold exactly (no tolerance): ``a`` ``(..., m, 2)``, ``b`` ``(..., m)``,
    ``w`` ``(..., 2)`` → ``(..., m)``."""
    a = np.asarray(a, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    return a[..., 0] * w[..., None, 0] + a[..., 1] * w[..., None, 1] >= np.asarray(b, dtype=np.float64)


def residuals(a: ArrayLike, b: ArrayLike, w: ArrayLike) -> FloatArray:
    """``aᵀw − b`` per row (``≥ 0`` where satisfied), shapes as :func:`satisfies`."""
    a = np.asarray(a, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    return a[..., 0] * w[..., None, 0] + a[..., 1] * w[..., None, 1] - np.asarray(b, dtype=np.float64)


def largest_speed_along(a: ArrayLike, b: ArrayLike, direction: ArrayLike, max_speed_m_s: float) -> FloatArray:
    """The largest ``s ∈ [0, max_speed]`` with ``aⱼᵀ(s·d) ≥ bⱼ`` for every row: ``(...)`` m/s.

    Along a fixed unit direction ``d`` each row is a bound on ``s``: rows with ``aᵀd < 0`` give
    ``s ≤ b/(aᵀd)``, rows with ``aᵀd > 0`` give ``s ≥ b/(aᵀd)``, rows with ``aᵀd = 0`` need
    ``0 ≥ b``. Inside the safe set every ``b ≤ 0``, so ``s = 0`` is feasible and the answer is the
    smallest upper bound (capped at ``max_speed``); where the bounds leave no ``s`` at all (outside
    the safe set) it is 0. ``a`` ``(..., m, 2)``, ``b`` ``(..., m)``, ``d`` ``(..., 2)``.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    ad = a[..., 0] * d[..., None, 0] + a[..., 1] * d[..., None, 1]
    safe_ad = np.where(ad != 0.0, ad, 1.0)
    upper = np.min(np.where(ad < 0.0, b / safe_ad, np.inf), axis=-1, initial=np.inf)
    lower = np.max(np.where(ad > 0.0, b / safe_ad, -np.inf), axis=-1, initial=-np.inf)
    blocked = np.any((ad == 0.0) & (b > 0.0), axis=-1)
    # A relative hair (1e-12) below the tightest bound, so that rounding of b/(aᵀd) and of the
    # product aᵀ(s·d) never turns a certified motion into a violated row.
    speed = np.minimum(upper * (1.0 - 1e-12), max_speed_m_s)
    ok = (speed >= np.maximum(lower, 0.0)) & ~blocked
    return np.where(ok, speed, 0.0)


def constraint_labels(num_boulders: int) -> tuple[str, ...]:
    """Human names of the rows, in order: ``boulder 0``, ..., then the walls."""
    return tuple(f"boulder {i}" for i in range(num_boulders)) + tuple(f"wall {n}" for n in WALL_NAMES)
