"""The exact solver: a 2-variable QP solved by enumerating its possible active sets.

``w* = argmin ‖w − t‖²  s.t.  âⱼᵀw ≥ b̂ⱼ`` (unit normals ``âⱼ``, ``b̂ⱼ`` in m/s) with ``w = 0``
feasible. The optimum is the projection of ``t`` onto a convex polygon, so it lies either at
``t`` itself, on one edge (the projection of ``t`` onto that edge's line) or at a vertex (the
intersection of two lines). Among those candidates the feasible one nearest to ``t`` is the
optimum; ``w = 0`` is added last as a candidate that is always feasible, so an answer exists
even when rounding rejects a near-degenerate vertex.

Rows that cannot bind are dropped first: any ``w`` with ``‖w‖ ≤ ‖t‖`` has ``âᵀw ≥ −‖t‖``, so a
row with ``b̂ < −‖t‖`` holds for every candidate that could be optimal (the optimum of a problem
with ``0`` feasible has ``‖w*‖ ≤ ‖t‖``). Near a boulder only that boulder and at most two walls
remain, which is what makes the batched solver cheap.

Two implementations of one algorithm:

* :func:`solve_qp` — batched over a leading axis in numpy, no Python loop over problems;
* :func:`solve_single` — one whole filter problem in plain Python floats (numpy costs about a
  microsecond per call, which alone would exceed the latency budget).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

FEASIBILITY_TOL = 1e-10
"""A candidate may violate a normalised row by ``FEASIBILITY_TOL·(1 + |b̂|)`` m/s (rounding of
the projection and intersection formulas is ~1e-16)."""
PARALLEL_TOL = 1e-12
"""Two lines whose unit normals have a cross product below this have no usable vertex."""
_BIND_TOL = 1e-9


@functools.lru_cache(maxsize=64)
def _pairs(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    return np.triu_indices(k, 1)


def solve_qp(a_hat: FloatArray, b_hat: FloatArray, target: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Batched exact QP.

    Args:
        a_hat: unit normals, shape ``(n, m, 2)`` (an all-zero row is a disabled constraint).
        b_hat: offsets in m/s, shape ``(n, m)``; ``w = 0`` must satisfy every row.
        target: the velocity to approach, shape ``(n, 2)`` (m/s).

    Returns:
        ``(w, ok)``: the minimiser ``(n, 2)`` and whether it was found among the edge and vertex
        candidates (``False`` only if rounding rejected all of them and ``w = 0`` was returned).
    """
    n, m = b_hat.shape
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool)
    t_norm = np.sqrt(target[:, 0] * target[:, 0] + target[:, 1] * target[:, 1])
    relevant = b_hat >= -t_norm[:, None] - _BIND_TOL
    counts = relevant.sum(axis=1)
    k = int(counts.max()) if m else 0
    if k == 0:
        return target.copy(), np.ones(n, dtype=bool)
    single = counts == 1
    if k > 1 and np.any(single):
        # Most corrections involve one row only (one boulder, or one wall): the candidates are
        # the target and its projection, solved in closed form; the rest take the general path.
        w = np.empty((n, 2))
        ok = np.ones(n, dtype=bool)
        w[single] = _one_row(a_hat[single], b_hat[single], relevant[single], target[single])
        rest = ~single
        w[rest], ok[rest] = solve_qp(a_hat[rest], b_hat[rest], target[rest])
        return w, ok
    if k == 1:
        return _one_row(a_hat, b_hat, relevant, target), np.ones(n, dtype=bool)
    # Compact each problem's relevant rows, in their original order, to the front of k slots;
    # spare slots hold a disabled row (zero normal, always satisfied) that yields no candidate.
    # Always compacting keeps the candidate list of a problem independent of the rest of the
    # batch, so a batch gives bit for bit the answers of solve_single.
    rows_i, cols = np.nonzero(relevant)
    slot = np.arange(rows_i.size) - np.repeat(np.cumsum(counts) - counts, counts)
    a = np.zeros((n, k, 2))
    b = np.full((n, k), -1.0)
    a[rows_i, slot] = a_hat[rows_i, cols]
    b[rows_i, slot] = b_hat[rows_i, cols]
    a0, a1 = a[:, :, 0], a[:, :, 1]
    t0, t1 = target[:, 0:1], target[:, 1:2]

    # Projections of the target on each line (disabled rows give no candidate).
    shift = b - (a0 * t0 + a1 * t1)
    proj0, proj1 = t0 + shift * a0, t1 + shift * a1
    proj_ok = (a0 * a0 + a1 * a1) > 0.5

    # Vertices: each pair of lines, by Cramer's rule.
    i, j = _pairs(k)
    det = a0[:, i] * a1[:, j] - a1[:, i] * a0[:, j]
    vert_ok = np.abs(det) > PARALLEL_TOL
    safe_det = np.where(vert_ok, det, 1.0)
    vert0 = (b[:, i] * a1[:, j] - b[:, j] * a1[:, i]) / safe_det
    vert1 = (a0[:, i] * b[:, j] - a0[:, j] * b[:, i]) / safe_det

    zeros = np.zeros((n, 1))
    c0 = np.concatenate([t0, proj0, vert0, zeros], axis=1)
    c1 = np.concatenate([t1, proj1, vert1, zeros], axis=1)
    valid = np.concatenate([np.ones((n, 1), dtype=bool), proj_ok, vert_ok, np.ones((n, 1), dtype=bool)], axis=1)

    slack = a0[:, None, :] * c0[:, :, None] + a1[:, None, :] * c1[:, :, None] - b[:, None, :]
    feasible = np.all(slack >= -FEASIBILITY_TOL * (1.0 + np.abs(b[:, None, :])), axis=2) & valid
    d0, d1 = c0 - t0, c1 - t1
    dist2 = np.where(feasible, d0 * d0 + d1 * d1, np.inf)
    best = np.argmin(dist2, axis=1)
    rows = np.arange(n)
    w = np.stack([c0[rows, best], c1[rows, best]], axis=1)
    return w, best != c0.shape[1] - 1


def _one_row(a_hat: FloatArray, b_hat: FloatArray, relevant: NDArray[np.bool_], target: FloatArray
             ) -> FloatArray:
    """:func:`solve_qp` for problems with exactly one relevant row: the target if it satisfies
    the row within tolerance, else its projection (``w = 0`` is never strictly nearer, since
    ``0`` satisfies the row). Same arithmetic as the general path."""
    col = np.argmax(relevant, axis=1)
    rows = np.arange(len(col))
    a0, a1, b = a_hat[rows, col, 0], a_hat[rows, col, 1], b_hat[rows, col]
    t0, t1 = target[:, 0], target[:, 1]
    shift = b - (a0 * t0 + a1 * t1)
    keep = a0 * t0 + a1 * t1 - b >= -FEASIBILITY_TOL * (1.0 + np.abs(b))
    return np.stack([np.where(keep, t0, t0 + shift * a0), np.where(keep, t1, t1 + shift * a1)], axis=1)


def solve_single(px: float, py: float, boulders: Sequence[Sequence[float]], wx: float, wy: float,
                 radius_m: float, gamma: float, dt_s: float, map_size_m: float, wall_margin_m: float
                 ) -> tuple[float, float, int] | None:
    """One filter problem in plain floats: rows, nominal check, then the candidates.

    Returns ``(wx*, wy*, code)`` with ``code`` 0 = nominal feasible (returned as given),
    1 = corrected; or ``None`` when the rover is outside the safe set (the caller's batched
    recovery path handles that rare case). The arithmetic of each row is written exactly as in
    :mod:`marsnav.safety.barriers`, so both paths agree on which nominals are feasible.
    """
    r2 = radius_m * radius_m
    two_dt = 2.0 * dt_s
    far = map_size_m - wall_margin_m
    feasible = True
    offsets = []
    for c in boulders:
        p0 = px - c[0]
        p1 = py - c[1]
        norm2 = p0 * p0 + p1 * p1
        h = norm2 - r2
        if h < 0.0:
            return None
        if not (two_dt * p0 * wx + two_dt * p1 * wy >= -gamma * h):
            feasible = False
        offsets.append((p0, p1, norm2, h))
    walls = ((1.0, 0.0, px - wall_margin_m), (-1.0, 0.0, far - px),
             (0.0, 1.0, py - wall_margin_m), (0.0, -1.0, far - py))
    for n0, n1, h in walls:
        if h < 0.0:
            return None
        if not ((dt_s * n0) * wx + (dt_s * n1) * wy >= -gamma * h):
            feasible = False
    if feasible:
        return wx, wy, 0

    limit = -math.sqrt(wx * wx + wy * wy) - _BIND_TOL
    rows = []
    for p0, p1, norm2, h in offsets:
        norm = math.sqrt(norm2)
        if norm < 1e-12:
            a0, a1, norm = 1.0, 0.0, 1e-12
        else:
            a0, a1 = p0 / norm, p1 / norm
        b = (-gamma * h) / (two_dt * norm)
        if b >= limit:
            rows.append((a0, a1, b))
    for n0, n1, h in walls:
        b = (-gamma * h) / dt_s
        if b >= limit:
            rows.append((n0, n1, b))

    best = (0.0, 0.0)
    best_d2 = math.inf
    candidates = [(wx, wy)]
    for a0, a1, b in rows:
        shift = b - (a0 * wx + a1 * wy)
        candidates.append((wx + shift * a0, wy + shift * a1))
    for i in range(len(rows)):
        ai0, ai1, bi = rows[i]
        for j in range(i + 1, len(rows)):
            aj0, aj1, bj = rows[j]
            det = ai0 * aj1 - ai1 * aj0
            if abs(det) > PARALLEL_TOL:
                candidates.append(((bi * aj1 - bj * ai1) / det, (ai0 * bj - aj0 * bi) / det))
    for c0, c1 in candidates:
        d0, d1 = c0 - wx, c1 - wy
        d2 = d0 * d0 + d1 * d1
        if d2 >= best_d2:
            continue
        for a0, a1, b in rows:
            if a0 * c0 + a1 * c1 - b < -FEASIBILITY_TOL * (1.0 + abs(b)):
                break
        else:
            best, best_d2 = (c0, c1), d2
    # w = 0 (always feasible) comes last, as in solve_qp: it wins only when strictly nearer.
    if wx * wx + wy * wy < best_d2:
        best = (0.0, 0.0)
    return best[0], best[1], 1
