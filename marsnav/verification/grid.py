"""A fine-grid shortest path: the independent reference the oracle is validated against.

Nodes are the free points of a square lattice of spacing ``h`` over the map plus the exact
start; edges join lattice points that differ by a primitive offset ``(a, b)`` with
``max(|a|, |b|) ≤ reach`` (so directions are resolved to within ``atan(1/reach)``) and whose
straight segment stays out of every open disk. Every node may finish with a straight leg to the
nearest point of the target square when that leg is clear. Every path it finds is feasible, so
it is never shorter than the true shortest path; it exceeds it by the lattice's direction and
placement error, which shrinks with ``h`` and ``1/reach`` (``oracle_check`` measures it; the
figures are in results/README.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from marsnav.env.config import DEFAULT_CONFIG, EnvConfig
from marsnav.verification.oracle import segments_blocked


def primitive_offsets(reach: int) -> np.ndarray:
    """Lattice steps ``(a, b)`` with ``gcd(a, b) = 1`` and ``max(|a|, |b|) ≤ reach``, one of each
    ± pair (edges are added both ways), shape ``(m, 2)``."""
    if reach < 1:
        raise ValueError(f"reach must be >= 1, got {reach}")
    steps = [(a, b) for a in range(0, reach + 1) for b in range(-reach, reach + 1)
             if (a > 0 or b > 0) and math.gcd(a, abs(b)) == 1]
    return np.array(steps, dtype=np.int64)


def grid_path_length(start: ArrayLike, target: ArrayLike, centres: ArrayLike, radius: float,
                     spacing: float = 0.1, reach: int = 5, rules: EnvConfig = DEFAULT_CONFIG) -> float:
    """Length (m) of the shortest lattice path from ``start`` to the target square.

    Args:
        start, target: shape ``(2,)``, metres. centres: ``(k, 2)``. radius: disk radius (m).
        spacing: lattice spacing ``h`` (m). reach: largest lattice step (in units of ``h``).
        rules: the rules whose map (``map_size_m``, the lattice covers it) and target square
            (``target_half_size_m``) the scenario has; the system configuration's by default.

    Returns:
        the length, ``inf`` when the lattice finds no path.
    """
    half_size, map_size = rules.target_half_size_m, rules.map_size_m
    start = np.asarray(start, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    count = int(round(map_size / spacing)) + 1
    axis = np.linspace(0.0, map_size, count)
    gx, gy = np.meshgrid(axis, axis, indexing="ij")
    points = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    free = np.ones(points.shape[0], dtype=bool)
    for c in centres:
        free &= np.sum((points - c) ** 2, axis=-1) >= radius * radius
    index = np.arange(points.shape[0]).reshape(count, count)

    src, dst, weight = [], [], []

    def add(a_ids: np.ndarray, b_ids: np.ndarray, p: np.ndarray, q: np.ndarray) -> None:
        ok = ~segments_blocked(p[None], q[None], centres[None], radius)[0]
        src.append(a_ids[ok])
        dst.append(b_ids[ok])
        weight.append(np.hypot(*(q - p)[ok].T))

    for a, b in primitive_offsets(reach):
        i0, i1 = max(0, -a), count - max(0, a)
        j0, j1 = max(0, -b), count - max(0, b)
        a_ids = index[i0:i1, j0:j1].ravel()
        b_ids = index[i0 + a:i1 + a, j0 + b:j1 + b].ravel()
        keep = free[a_ids] & free[b_ids]
        add(a_ids[keep], b_ids[keep], points[a_ids[keep]], points[b_ids[keep]])
    start_id = points.shape[0]
    # The exact start joins every free lattice point within the reach.
    near = np.flatnonzero(free & (np.max(np.abs(points - start), axis=-1) <= reach * spacing))
    add(np.full(near.size, start_id), near, np.repeat(start[None], near.size, axis=0), points[near])
    n_und = len(src)
    sink = start_id + 1
    everyone = np.concatenate([np.flatnonzero(free), [start_id]])
    where = np.vstack([points, start[None]])[everyone]
    ends = np.clip(where, target - half_size, target + half_size)
    ok = ~segments_blocked(where[None], ends[None], centres[None], radius)[0]
    rows = np.concatenate(src + dst[:n_und] + [everyone[ok]])
    cols = np.concatenate(dst + src[:n_und] + [np.full(int(ok.sum()), sink)])
    vals = np.concatenate(weight + weight[:n_und] + [np.hypot(*(ends - where)[ok].T)])
    graph = csr_matrix((vals, (rows, cols)), shape=(sink + 1, sink + 1))
    return float(dijkstra(graph, directed=True, indices=start_id)[sink])
