"""The oracle: the exact shortest collision-free path to the target square, batched.

The rover centre must stay out of the open disks of radius ``R`` (the guarded radius: boulder
radius + clearance, 2 m by the assignment's rule) and inside the closed map ``[0, L]²``; it has
arrived once it touches the closed target square. The shortest such path is a chain of straight
segments tangent to the disks and arcs along the disk boundaries, so it lives on a finite
*visibility graph*:

* nodes: the start, and points on each circle — tangent points from the start, bitangent
  points between every two circles (2 outer, 2 inner tangents), tangent points from the four
  square corners, and the four axis points (angles 0, π/2, π, 3π/2);
* edges: start → its tangent points, bitangent segments, arcs between angularly adjacent points
  on the same circle (both ways round), each kept only if it stays out of every disk and
  inside the map;
* arrival legs: the start → the nearest point of the square and → each corner; a corner's
  tangent point → that corner; an axis point → the nearest point of the square.

Why these arrival legs are enough: a shortest path ends either at a corner or perpendicular to
an edge (otherwise sliding the end point along the edge shortens it), and it leaves its last
disk tangentially, so its last leg is a corner tangent or an axis-parallel tangent.

The graphs of a whole batch become one sparse graph with a super source joined to every node by
its arrival leg (directed); one run of scipy's Dijkstra then yields every scenario's distance at
once. Scenarios whose straight segment to the square is clear skip the graph entirely.

Assumes pairwise disjoint disks (true for the assignment's placement: centres > 6.8 m apart
and ``R`` ≤ 3.4 m) and a start outside every disk; both are checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

FloatArray = NDArray[np.float64]

_TOUCH = 1e-9
"""Relative tolerance on ``R²``: a segment that touches a disk (tangent) is not blocked."""
_MAP_TOL = 1e-9
"""Absolute tolerance (m) for points and arcs on the map edge."""
_CHUNK = 4096
"""Scenarios per sparse graph: bounds memory (~0.6 kB of edges per scenario)."""

_CORNER_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
_AXIS_ANGLES = np.array([0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi])
# Slot layout of the points on each circle (see _slots).
_S_SLOTS = slice(0, 2)
_CORNER_SLOTS = slice(2, 10)
_AXIS_SLOTS = slice(10, 14)
_PAIR_BASE = 14
# Bitangent slot s on circle i (towards j) meets slot _PARTNER[s] on circle j (towards i).
_PARTNER = np.array([1, 0, 2, 3])


@dataclass(frozen=True)
class Routes:
    """The oracle's shortest paths, per scenario: what an F1 reference needs of their shape."""

    length_m: FloatArray
    """Path length (``inf`` where no path exists)."""
    first_heading_rad: FloatArray
    """Direction of the path's first straight leg (the rover must turn to it first)."""
    arc_turn_rad: FloatArray
    """Total heading change along the path's arcs round the disks (the path is smooth at every
    tangent point, so this is all the turning it needs after the first leg)."""


def oracle_routes(start: ArrayLike, target: ArrayLike, centres: ArrayLike, radius: float,
                  half_size: float, map_size: float) -> Routes:
    """:func:`oracle_lengths` with the shape of each path (batched shapes only: ``(N, 2)``,
    ``(N, 2)``, ``(N, k, 2)``)."""
    start, target, centres = _batch(start, target, centres, radius)
    length, first, turn = np.empty(len(start)), np.zeros((len(start), 2)), np.zeros(len(start))
    for lo in range(0, start.shape[0], _CHUNK):
        hi = min(lo + _CHUNK, start.shape[0])
        length[lo:hi], first[lo:hi], turn[lo:hi] = _lengths(
            start[lo:hi], target[lo:hi], centres[lo:hi], float(radius), float(half_size), float(map_size))
    leg = first - start
    return Routes(length, np.arctan2(leg[:, 1], leg[:, 0]), turn)


def oracle_lengths(start: ArrayLike, target: ArrayLike, centres: ArrayLike, radius: float,
                   half_size: float, map_size: float) -> FloatArray:
    """Length (m) of the shortest path from ``start`` to the target square avoiding the disks.

    Args:
        start: rover start, shape ``(2,)`` or ``(N, 2)``, metres.
        target: target square centre, ``(2,)`` or ``(N, 2)``.
        centres: disk centres (boulders), ``(k, 2)`` or ``(N, k, 2)``.
        radius: guarded radius ``R`` (m) of every disk; the path may touch a disk, not enter it.
        half_size: half side of the axis-aligned target square (m).
        map_size: side ``L`` of the map ``[0, L]²`` (m); the path stays inside it.

    Returns:
        shape ``()`` or ``(N,)``: the exact length, ``inf`` where no path exists (a start walled
        in by disks and map edges).

    Raises:
        ValueError: bad shapes, a start inside a disk, or overlapping disks.
    """
    single = np.ndim(start) == 1
    if single:
        start, target, centres = np.asarray(start)[None], np.asarray(target)[None], np.asarray(centres)[None]
    length = oracle_routes(start, target, centres, radius, half_size, map_size).length_m
    return length[0] if single else length


def f1_reference_times(length_m: ArrayLike, first_heading_rad: ArrayLike, arc_turn_rad: ArrayLike,
                       speed_m_s: float, dt_s: float, turn_rate_rad_s: float,
                       initial_yaw_rad: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """What the oracle's path costs a turn-or-drive rover (F1): ``(reference_s, lower_bound_s)``.

    * **reference**: the path executed by F1's kinematics in whole control cycles: turn in place
      from the spawn heading to the first leg, and along the arcs, at the turn-rate limit
      (``ceil(total turn / ω_max·Δt)`` cycles), and drive the length at ``v``
      (``ceil(L / v·Δt)`` cycles). The path is smooth at every tangent point, so that is all
      its turning.
    * **lower bound**: ``L / v`` plus the initial turn at ``ω_max``, in continuous time.

    Inputs of shape ``(N,)`` (an :class:`Routes`' arrays); ``inf`` where no path exists.
    """
    length = np.asarray(length_m, dtype=np.float64)
    initial = np.abs(np.angle(np.exp(1j * (np.asarray(first_heading_rad) - initial_yaw_rad))))
    turn = initial + np.asarray(arc_turn_rad, dtype=np.float64)
    # A hair below whole numbers counts as whole: the path lengths carry rounding.
    turn_cycles = np.ceil(turn / (turn_rate_rad_s * dt_s) - 1e-9)
    drive_cycles = np.ceil(length / (speed_m_s * dt_s) - 1e-9)
    reference = (turn_cycles + drive_cycles) * dt_s
    lower = length / speed_m_s + initial / turn_rate_rad_s
    return reference, lower


def _batch(start: ArrayLike, target: ArrayLike, centres: ArrayLike, radius: float
           ) -> tuple[FloatArray, FloatArray, FloatArray]:
    start = np.asarray(start, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    centres = np.asarray(centres, dtype=np.float64)
    if (start.ndim != 2 or start.shape[1] != 2 or target.shape != start.shape
            or centres.ndim != 3 or centres.shape[0] != start.shape[0] or centres.shape[2] != 2):
        raise ValueError("oracle_lengths expects start (N, 2), target (N, 2), centres (N, k, 2) "
                         f"(or (2,), (2,), (k, 2)); got {start.shape}, {target.shape}, {centres.shape}")
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a finite number > 0, got {radius!r}")
    _check_geometry(start, centres, radius)
    return start, target, centres


def oracle_times(start: ArrayLike, target: ArrayLike, centres: ArrayLike, radius: float,
                 speed_m_s: float, half_size: float, map_size: float) -> FloatArray:
    """The oracle path's duration (s) at ``speed_m_s`` (same shapes as :func:`oracle_lengths`)."""
    return oracle_lengths(start, target, centres, radius, half_size, map_size) / speed_m_s


def _check_geometry(start: FloatArray, centres: FloatArray, radius: float) -> None:
    if centres.shape[1] == 0:
        return
    gap = np.hypot(*np.moveaxis(centres - start[:, None], -1, 0))
    if np.any(gap < radius):
        bad = int(np.argmax(np.any(gap < radius, axis=1)))
        raise ValueError(f"scenario {bad}: the start lies inside a disk of radius {radius} m "
                         "(already in collision); the oracle needs a safe start")
    if centres.shape[1] >= 2:
        d = centres[:, :, None] - centres[:, None]
        dist = np.hypot(d[..., 0], d[..., 1])
        dist[:, np.arange(centres.shape[1]), np.arange(centres.shape[1])] = np.inf
        if np.any(dist <= 2 * radius):
            bad = int(np.argmax(np.any(dist <= 2 * radius, axis=(1, 2))))
            raise ValueError(f"scenario {bad}: disks of radius {radius} m overlap (centres "
                             f"{np.min(dist[bad]):.3f} m apart); the oracle needs disjoint disks")


def _nearest_on_square(point: FloatArray, target: FloatArray, half_size: float) -> FloatArray:
    """Nearest point of the closed square to ``point``; ``target`` broadcasts against it."""
    return np.clip(point, target - half_size, target + half_size)


def segments_blocked(p: FloatArray, q: FloatArray, centres: FloatArray, radius: float) -> NDArray[np.bool_]:
    """True where the segment ``p → q`` enters an open disk (touching is allowed).

    Shapes: ``p``, ``q`` ``(N, E, 2)``; ``centres`` ``(N, k, 2)``; result ``(N, E)``.
    """
    # Components spelled out: this is the oracle's hot loop, and (N, E, k) temporaries are
    # several times cheaper than einsum over (N, E, k, 2) ones.
    px, py = p[..., 0, None], p[..., 1, None]
    dx, dy = q[..., 0, None] - px, q[..., 1, None] - py
    rx = centres[:, None, :, 0] - px
    ry = centres[:, None, :, 1] - py
    length2 = dx * dx + dy * dy
    t = np.clip((rx * dx + ry * dy) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    ex, ey = rx - t * dx, ry - t * dy
    return np.any(ex * ex + ey * ey < radius * radius * (1.0 - _TOUCH), axis=-1)


def _tangent_angles(points: FloatArray, centres: FloatArray, radius: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Angles on each circle of the two tangent points seen from each point.

    ``points`` (N, p, 2), ``centres`` (N, k, 2) → angles (N, p, k, 2) and existence (N, p, k).
    """
    rel = points[:, :, None, :] - centres[:, None, :, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    phi = np.arctan2(rel[..., 1], rel[..., 0])
    exists = dist >= radius
    alpha = np.arccos(np.clip(radius / np.where(exists, dist, radius), -1.0, 1.0))
    return np.stack([phi + alpha, phi - alpha], axis=-1), exists


def _slots(start: FloatArray, corners: FloatArray, centres: FloatArray,
           radius: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Angles (N, k, M) of every candidate point on every circle, and whether it exists.

    Slots per circle: 0–1 tangents from the start, 2–9 tangents from corner q (2 + 2q + side),
    10–13 axis points, then 4 bitangent points towards each other circle j (in order of j).
    """
    n, k = centres.shape[:2]
    m = _PAIR_BASE + 4 * (k - 1)
    angles = np.zeros((n, k, m))
    exists = np.ones((n, k, m), dtype=bool)
    a, e = _tangent_angles(start[:, None], centres, radius)
    angles[:, :, _S_SLOTS] = a[:, 0]
    exists[:, :, _S_SLOTS] = e[:, 0, :, None]
    a, e = _tangent_angles(corners, centres, radius)  # (N, 4, k, 2)
    angles[:, :, _CORNER_SLOTS] = a.transpose(0, 2, 1, 3).reshape(n, k, 8)
    exists[:, :, _CORNER_SLOTS] = np.repeat(e.transpose(0, 2, 1), 2, axis=-1)
    angles[:, :, _AXIS_SLOTS] = _AXIS_ANGLES
    if k >= 2:
        u = centres[:, None, :, :] - centres[:, :, None, :]  # u[i, j] = c_j − c_i
        dist = np.hypot(u[..., 0], u[..., 1])
        phi = np.arctan2(u[..., 1], u[..., 0])
        ratio = np.where(dist > 0, 2 * radius / np.where(dist > 0, dist, 1.0), 1.0)
        alpha = np.arccos(np.clip(ratio, -1.0, 1.0))
        pair = np.stack([phi + 0.5 * math.pi, phi - 0.5 * math.pi, phi + alpha, phi - alpha], axis=-1)
        for i in range(k):
            others = [j for j in range(k) if j != i]
            angles[:, i, _PAIR_BASE:] = pair[:, i, others].reshape(n, 4 * (k - 1))
    # A point whose tangent does not exist sits at angle 0 (a real point of the circle, so the
    # arcs through it stay correct) and keeps no segment or arrival edge.
    angles = np.where(exists, angles, 0.0)
    return angles, exists


def _pair_slot(i: int, j: int) -> int:
    """First slot on circle ``i`` of its bitangent points towards circle ``j``."""
    return _PAIR_BASE + 4 * (j if j < i else j - 1)


def _lengths(start: FloatArray, target: FloatArray, centres: FloatArray, radius: float,
             half_size: float, map_size: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(length, first point after the start, arc turning)`` of each scenario's shortest path."""
    n, k = centres.shape[:2]
    corners = target[:, None, :] + half_size * _CORNER_SIGNS  # (N, 4, 2)
    ends = np.concatenate([_nearest_on_square(start, target, half_size)[:, None], corners], axis=1)
    direct = np.hypot(*np.moveaxis(ends - start[:, None], -1, 0))  # (N, 5)
    if k:
        blocked = segments_blocked(np.repeat(start[:, None], 5, axis=1), ends, centres, radius)
        direct = np.where(blocked, np.inf, direct)
    result = direct[:, 0].copy()
    first = ends[:, 0].copy()
    turn = np.zeros(n)
    hard = np.flatnonzero(~np.isfinite(result))
    if hard.size:
        # The nearest point is hidden: the answer may still be a straight leg to a corner, or a
        # path around disks; the graph search decides.
        best = np.argmin(direct[hard], axis=1)
        result[hard], first[hard], turn[hard] = _pruned_graph_lengths(
            start[hard], target[hard], centres[hard], corners[hard], direct[hard, best],
            ends[hard, best], radius, half_size, map_size)
    return result, first, turn


def _pruned_graph_lengths(start: FloatArray, target: FloatArray, centres: FloatArray, corners: FloatArray,
                          start_leg: FloatArray, start_end: FloatArray, radius: float, half_size: float,
                          map_size: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Graph search on the disks that can matter, exact by a bound check.

    Every point ``x`` of a path of length ``ℓ`` has ``|S − x| + dist(x, square) ≤ ℓ``. A disk
    with ``|S − c| + dist(c, square) − 2R > U`` has no such point for ``ℓ ≤ U``, so a path of
    length ``≤ U`` found without those disks never enters them: it is the exact answer. Where
    the search without them returns more than ``U``, it is repeated with every disk. With
    ``U = 1.2·(straight distance) + 1 m`` most detours involve 1–3 of the 6 disks, and the
    graph (∝ k²) shrinks accordingly.
    """
    straight = np.hypot(*np.moveaxis(_nearest_on_square(start, target, half_size) - start, -1, 0))
    bound = 1.2 * straight + 1.0
    to_centre = np.hypot(*np.moveaxis(centres - start[:, None], -1, 0))
    centre_gap = centres - _nearest_on_square(centres, target[:, None], half_size)
    from_centre = np.hypot(centre_gap[..., 0], centre_gap[..., 1])
    relevant = to_centre + from_centre - 2 * radius <= bound[:, None]
    count = relevant.sum(axis=1)
    order = np.argsort(~relevant, axis=1, kind="stable")  # relevant disks first
    out = np.full(start.shape[0], np.inf)
    first = np.zeros((start.shape[0], 2))
    turn = np.zeros(start.shape[0])

    def solve(rows: NDArray[np.intp], discs: FloatArray) -> None:
        out[rows], first[rows], turn[rows] = _graph_lengths(
            start[rows], target[rows], discs, corners[rows], start_leg[rows], start_end[rows],
            radius, half_size, map_size)

    for c in np.unique(count):
        rows = np.flatnonzero(count == c)
        if c == 0:  # cannot happen for a blocked line (its blocker is relevant); stay exact anyway
            rows_all = rows
        else:
            solve(rows, np.take_along_axis(centres[rows], order[rows, :c, None], axis=1))
            rows_all = rows[~(out[rows] <= bound[rows])]
        if rows_all.size:
            solve(rows_all, centres[rows_all])
    return out, first, turn


def _graph_lengths(start: FloatArray, target: FloatArray, centres: FloatArray, corners: FloatArray,
                   start_leg: FloatArray, start_end: FloatArray, radius: float, half_size: float,
                   map_size: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    n, k = centres.shape[:2]
    angles, exists = _slots(start, corners, centres, radius)
    m = angles.shape[2]
    points = centres[:, :, None, :] + radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    in_map = np.all((points >= -_MAP_TOL) & (points <= map_size + _MAP_TOL), axis=-1)
    usable = exists & in_map
    nodes = 1 + k * m  # start, then circle i slot s at 1 + i·m + s
    base = np.arange(n)[:, None] * nodes
    flat = points.reshape(n, k * m, 2)

    def node(i: int, s: NDArray[np.int64] | int) -> NDArray[np.int64]:
        return 1 + i * m + np.asarray(s)

    # Straight segments (undirected) and arrival legs (super source → node), tested together.
    seg_a, seg_b, seg_p, seg_q, seg_ok = [], [], [], [], []
    for i in range(k):  # start → its tangent points on circle i
        ids = node(i, np.arange(2))
        seg_a.append(np.zeros(2, dtype=np.int64))
        seg_b.append(ids)
        seg_p.append(np.repeat(start[:, None], 2, axis=1))
        seg_q.append(flat[:, ids - 1])
        seg_ok.append(usable[:, i, _S_SLOTS])
    for i in range(k):  # bitangents, each once
        for j in range(i + 1, k):
            si, sj = _pair_slot(i, j) + np.arange(4), _pair_slot(j, i) + _PARTNER
            seg_a.append(node(i, si))
            seg_b.append(node(j, sj))
            seg_p.append(flat[:, node(i, si) - 1])
            seg_q.append(flat[:, node(j, sj) - 1])
            seg_ok.append(usable[:, i, si] & usable[:, j, sj])
    n_seg = sum(a.size for a in seg_a)
    leg_node, leg_p, leg_q, leg_ok = [], [], [], []
    corner_of_slot = np.repeat(np.arange(4), 2)
    for i in range(k):
        ids = node(i, np.arange(2, 10))
        leg_node.append(ids)
        leg_p.append(flat[:, ids - 1])
        leg_q.append(corners[:, corner_of_slot])
        leg_ok.append(usable[:, i, _CORNER_SLOTS])
        ids = node(i, np.arange(10, 14))
        leg_node.append(ids)
        leg_p.append(flat[:, ids - 1])
        leg_q.append(_nearest_on_square(flat[:, ids - 1], target[:, None], half_size))
        leg_ok.append(usable[:, i, _AXIS_SLOTS])
    p = np.concatenate(seg_p + leg_p, axis=1)
    q = np.concatenate(seg_q + leg_q, axis=1)
    ok = np.concatenate(seg_ok + leg_ok, axis=1) & ~segments_blocked(p, q, centres, radius)
    length = np.hypot(*np.moveaxis(q - p, -1, 0))

    src = [(base + np.concatenate(seg_a))[ok[:, :n_seg]]]
    dst = [(base + np.concatenate(seg_b))[ok[:, :n_seg]]]
    weight = [length[:, :n_seg][ok[:, :n_seg]]]

    # Arcs between angularly adjacent points on each circle, counter-clockwise from a to b.
    theta = np.mod(angles, 2 * math.pi)
    order = np.argsort(theta, axis=-1)
    a_ang = np.take_along_axis(theta, order, axis=-1)
    b_ang = np.roll(a_ang, -1, axis=-1)
    span = np.mod(b_ang - a_ang, 2 * math.pi)

    def covers(direction: float) -> NDArray[np.bool_]:
        return np.mod(direction - a_ang, 2 * math.pi) <= span

    cx, cy = centres[..., 0:1], centres[..., 1:2]
    x_hi = np.where(covers(0.0), 1.0, np.maximum(np.cos(a_ang), np.cos(b_ang)))
    x_lo = np.where(covers(math.pi), -1.0, np.minimum(np.cos(a_ang), np.cos(b_ang)))
    y_hi = np.where(covers(0.5 * math.pi), 1.0, np.maximum(np.sin(a_ang), np.sin(b_ang)))
    y_lo = np.where(covers(1.5 * math.pi), -1.0, np.minimum(np.sin(a_ang), np.sin(b_ang)))
    arc_ok = ((cx + radius * x_hi <= map_size + _MAP_TOL) & (cx + radius * x_lo >= -_MAP_TOL)
              & (cy + radius * y_hi <= map_size + _MAP_TOL) & (cy + radius * y_lo >= -_MAP_TOL))
    circle = np.arange(k)[None, :, None]
    arc_a = base[:, :, None] + 1 + circle * m + order
    arc_b = base[:, :, None] + 1 + circle * m + np.roll(order, -1, axis=-1)
    src.append(arc_a[arc_ok])
    dst.append(arc_b[arc_ok])
    weight.append(radius * span[arc_ok])

    src_all = np.concatenate(src)
    dst_all = np.concatenate(dst)
    w_all = np.concatenate(weight)
    # Undirected edges both ways; arrival legs one way, from the super source.
    sup = n * nodes
    leg_ids = np.concatenate(leg_node)
    leg_ok_all = ok[:, n_seg:]
    leg_len = length[:, n_seg:]
    rows = np.concatenate([src_all, dst_all, np.full(n, sup), np.full(int(leg_ok_all.sum()), sup)])
    cols = np.concatenate([dst_all, src_all, base[:, 0], (base + leg_ids)[leg_ok_all]])
    vals = np.concatenate([w_all, w_all, start_leg, leg_len[leg_ok_all]])
    finite = np.isfinite(vals)
    graph = csr_matrix((vals[finite], (rows[finite], cols[finite])), shape=(sup + 1, sup + 1))
    distance, predecessor = dijkstra(graph, directed=True, indices=sup, return_predecessors=True)
    # The rover's route is the tree path from its start back to the super source: the first
    # node after the start gives the first leg; consecutive nodes on one circle are an arc,
    # whose length over R is the heading change along it.
    start_node = base[:, 0]
    after = predecessor[start_node]
    points = np.concatenate([flat.reshape(-1, 2), np.zeros((1, 2))])  # circle nodes by local id - 1

    def local(node: NDArray[np.int64]) -> NDArray[np.int64]:
        return node - base[:, 0]

    direct = (after == sup) | (after < 0)
    first = np.where(direct[:, None], start_end,
                     points[np.where(direct, 0, np.arange(n) * (nodes - 1) + local(after) - 1)])
    turn = np.zeros(n)
    cur, nxt = start_node.copy(), after.copy()
    walking = ~direct
    while np.any(walking):
        a, b = local(cur) - 1, local(nxt) - 1
        on_one_circle = walking & (a >= 0) & (b >= 0) & (a // m == b // m) & (nxt != sup)
        turn += np.where(on_one_circle, (distance[cur] - distance[np.where(walking, nxt, cur)]) / radius, 0.0)
        cur = np.where(walking, nxt, cur)
        nxt = np.where(walking, predecessor[cur], nxt)
        walking = walking & (nxt != sup) & (nxt >= 0)
    return distance[start_node], first, turn
