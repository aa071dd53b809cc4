"""The rover's plan-view footprint against boulder disks: clearance at a pose, over a drive and
over a turn in place, exactly.

The footprint (:func:`marsnav.rover_spec.footprint`) is a union of parts, rectangles (chassis,
wheels) and circles (the caster), given in the body frame of the reference point (x forward,
y left). At a pose ``(x, y, ψ)`` the body frame is turned by ``ψ`` and moved to ``(x, y)``.

**Clearance** of a disk (centre ``c``, radius ``r``) from the footprint: the smallest over the
parts ``P`` of ``dist(c, P) − r``, where ``dist(c, P) ≥ 0`` is the distance from the centre to
the part (0 when the centre lies in it). When positive it is the gap between disk and
footprint; when negative they overlap, by ``r − dist`` (at most ``r``, once the centre is inside
a part). A **breach** is a clearance ``< 0``: the tolerance is 0, so touching exactly (clearance
0) is not a breach, as the assignment's rule counts its own limit as safe.

Over a motion the clearance is the smallest over every pose on the way. Each function computes
it exactly (up to rounding), in the body frame, where the rover stands still and the disk centre
moves instead:

* a **translation** at fixed heading moves the centre along a segment. A segment meets a
  rectangle iff they overlap on the two axes and on the segment's normal (separating axes); if
  they do not, they are closest at an endpoint of the segment or a corner of the rectangle (two
  disjoint convex polygons are closest at a vertex of one). To a circle: the distance from its
  centre to the segment, less its radius.
* a **turn in place** by the signed sweep ``δ`` about the reference point moves the centre along
  the arc of radius ``ρ = |c_body|`` from polar angle ``φ0`` to ``φ0 − δ``: the sweep's sign says
  which way (the shorter way is not assumed; ``|δ| ≥ 2π`` is the whole circle). The distance to
  a rectangle is smooth outside it, so along the arc it is smallest at an endpoint, where the
  arc crosses an edge (distance 0: the circle meets the edge's line inside the edge and the
  arc), or where the nearest rectangle point lies on the line through the origin: the arc point
  in the direction of a corner or of an edge normal (the four axes; the direction opposite a
  corner is a local maximum). To a circle: the arc point in the direction of its centre, else
  an endpoint.

Shapes broadcast: positions ``(..., 2)``, headings and sweeps ``(...)``, disk centres
``(..., 2)`` and the disk radius (scalar or ``(...)``) give clearances ``(...)``; e.g. rovers
``(N, 1, 2)`` against their boulders ``(N, k, 2)`` give ``(N, k)``. Metres and radians.
:func:`turn_and_drive_clearance_below` is the same exact sweep for a running minimum: it skips
the parts that bounds show cannot go below it (what a closed loop of 10⁶ episodes can afford).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.rover_spec import Footprint, footprint

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

TWO_PI = 2.0 * math.pi
ALONG_HEADING_TOL = 1e-12
"""A drive whose body-frame path leaves the x axis by at most this fraction of its length is
swept as a drive along the heading (an error of at most that fraction of the step, 5e-13 m for
0.5 m; a turn-or-drive plant's drive leaves it by rounding only, ~1e-16)."""
BOUND_SLACK_M = 1e-9
"""Rounding allowance of the bounds that let :func:`turn_and_drive_clearance_below` skip a
part: a part is swept exactly unless its bound clears the threshold by this much."""


@dataclass(frozen=True)
class FootprintParts:
    """A footprint as arrays, in the body frame (m): ``P`` rectangles, then ``Q`` circles; part
    ``i < P`` is rectangle ``i``, part ``P + j`` circle ``j``."""

    rect: FloatArray
    """``(P, 4)`` each rectangle's ``x_min, x_max, y_min, y_max``."""
    corner_x: FloatArray
    """``(P, 4)`` the rectangles' corners."""
    corner_y: FloatArray
    direction_x: FloatArray
    """``(P, 8)`` unit vectors of the directions where an arc about the origin can come nearest
    to each rectangle without touching it: its four corners' and the four axes."""
    direction_y: FloatArray
    circle: FloatArray
    """``(Q, 3)`` each circle's centre and radius."""
    reach_m: FloatArray
    """``(P + Q,)`` each part's farthest point from the reference point."""


def _inside(part: tuple[float, ...], rect: tuple[float, float, float, float]) -> bool:
    """Whether a rectangle ``(x_min, x_max, y_min, y_max)`` or circle ``(x, y, r)`` lies in ``rect``."""
    if len(part) == 3:
        x, y, r = part
        part = (x - r, x + r, y - r, y + r)
    return rect[0] <= part[0] and part[1] <= rect[1] and rect[2] <= part[2] and part[3] <= rect[3]


def essential_parts(shape: Footprint) -> Footprint:
    """``shape`` without the parts that lie inside a rectangle of it (the same union, so the same
    clearances: the caster lies inside the chassis seen from above)."""
    rects, circles = shape.rectangles, shape.circles
    kept_rects = tuple(r for i, r in enumerate(rects)
                       if not any(_inside(r, o) and (not _inside(o, r) or j < i) for j, o in enumerate(rects) if j != i))
    kept_circles = tuple(c for c in circles if not any(_inside(c, o) for o in kept_rects))
    return Footprint(rectangles=kept_rects, circles=kept_circles)


@functools.lru_cache(maxsize=8)
def footprint_parts(shape: Footprint) -> FootprintParts:
    """``shape`` as :class:`FootprintParts`, its :func:`essential_parts` only (computed once per
    footprint)."""
    shape = essential_parts(shape)
    rect = np.array(shape.rectangles, dtype=np.float64).reshape(-1, 4)
    x0, x1, y0, y1 = rect.T
    corner_x = np.stack([x0, x1, x1, x0], axis=-1)
    corner_y = np.stack([y0, y0, y1, y1], axis=-1)
    corner_norm = np.hypot(corner_x, corner_y)
    safe = np.where(corner_norm > 0, corner_norm, 1.0)
    axes_x = np.broadcast_to(np.array([1.0, 0.0, -1.0, 0.0]), (len(rect), 4))
    axes_y = np.broadcast_to(np.array([0.0, 1.0, 0.0, -1.0]), (len(rect), 4))
    circle = np.array(shape.circles, dtype=np.float64).reshape(-1, 3)
    reach = np.concatenate([np.max(corner_norm, axis=-1, initial=0.0),
                            np.hypot(circle[:, 0], circle[:, 1]) + circle[:, 2]])
    return FootprintParts(rect=rect, corner_x=corner_x, corner_y=corner_y,
                          direction_x=np.concatenate([corner_x / safe, axes_x], axis=-1),
                          direction_y=np.concatenate([corner_y / safe, axes_y], axis=-1),
                          circle=circle, reach_m=reach)


def _parts_of(shape: Footprint | None) -> FootprintParts:
    return footprint_parts(footprint() if shape is None else shape)


# --- distances in the body frame, one part per element ------------------------------------------

def _rect_point(px: FloatArray, py: FloatArray, x0: FloatArray, x1: FloatArray, y0: FloatArray,
                y1: FloatArray) -> FloatArray:
    """Distance from points to rectangles (0 inside); everything broadcasts."""
    dx = np.maximum(np.maximum(x0 - px, px - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - py, py - y1), 0.0)
    return np.hypot(dx, dy)


def _point_segment(px: FloatArray, py: FloatArray, ax: FloatArray, ay: FloatArray, ux: FloatArray,
                   uy: FloatArray) -> FloatArray:
    """Distance from ``p`` to the segment ``a → a + u`` (a zero-length one is its point)."""
    uu = ux * ux + uy * uy
    rx, ry = px - ax, py - ay
    t = np.clip((rx * ux + ry * uy) / np.where(uu > 0, uu, 1.0), 0.0, 1.0)
    return np.hypot(rx - t * ux, ry - t * uy)


def _rect_segment(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, rect: FloatArray,
                  corner_x: FloatArray, corner_y: FloatArray) -> FloatArray:
    """``(M,)`` segments ``a → b`` to their rectangles ``rect (M, 4)`` (corners ``(M, 4)``)."""
    x0, x1, y0, y1 = rect.T
    ux, uy = bx - ax, by - ay
    hit = ((np.minimum(ax, bx) <= x1) & (np.maximum(ax, bx) >= x0)
           & (np.minimum(ay, by) <= y1) & (np.maximum(ay, by) >= y0)
           & (np.abs(ux * (ay - 0.5 * (y0 + y1)) - uy * (ax - 0.5 * (x0 + x1)))
              <= 0.5 * (np.abs(uy) * (x1 - x0) + np.abs(ux) * (y1 - y0))))
    ends = np.minimum(_rect_point(ax, ay, x0, x1, y0, y1), _rect_point(bx, by, x0, x1, y0, y1))
    corners = _point_segment(corner_x, corner_y, ax[:, None], ay[:, None], ux[:, None], uy[:, None])
    return np.where(hit, 0.0, np.minimum(ends, np.min(corners, axis=-1)))


def _arc_end(qx: FloatArray, qy: FloatArray, sweep: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Where the body-frame point ``q`` ends when the rover turns by ``sweep``: ``q`` turned by
    ``−sweep``."""
    c, s = np.cos(sweep), np.sin(sweep)
    return c * qx + s * qy, c * qy - s * qx


def _on_arc(qx: FloatArray, qy: FloatArray, ex: FloatArray, ey: FloatArray, sweep: FloatArray,
            ux: FloatArray, uy: FloatArray) -> BoolArray:
    """Whether direction ``u`` (any length) points into the arc from ``q`` to ``e`` traced as the
    rover turns by ``sweep`` (the point turns by ``−sweep``). A zero sweep has no interior."""
    sign = -np.sign(sweep)
    after_start = sign * (qx * uy - qy * ux) >= 0
    before_end = sign * (ux * ey - uy * ex) >= 0
    span = np.abs(sweep)
    return (sweep != 0) & ((span >= TWO_PI) | np.where(span <= math.pi, after_start & before_end,
                                                        after_start | before_end))


def _rect_arc(qx: FloatArray, qy: FloatArray, sweep: FloatArray, rect: FloatArray, direction_x: FloatArray,
              direction_y: FloatArray) -> FloatArray:
    """``(M,)`` arcs (from ``q``, the rover turning by ``sweep``) to their rectangles ``(M, 4)``
    (candidate directions ``(M, 8)``)."""
    x0, x1, y0, y1 = rect.T
    ex, ey = _arc_end(qx, qy, sweep)
    best = np.minimum(_rect_point(qx, qy, x0, x1, y0, y1), _rect_point(ex, ey, x0, x1, y0, y1))
    rho = np.hypot(qx, qy)
    q = (qx[:, None], qy[:, None], ex[:, None], ey[:, None], sweep[:, None])
    inside = _on_arc(*q, direction_x, direction_y)
    px, py = rho[:, None] * direction_x, rho[:, None] * direction_y
    toward = _rect_point(px, py, x0[:, None], x1[:, None], y0[:, None], y1[:, None])
    best = np.minimum(best, np.min(np.where(inside, toward, np.inf), axis=-1))
    # Where the circle of radius rho meets each edge's line: (e, ±h) on x = e, (±h, e) on y = e.
    edge = np.stack([x0, x0, x1, x1, y0, y0, y1, y1], axis=-1)
    h2 = rho[:, None] ** 2 - edge * edge
    h = np.sqrt(np.maximum(h2, 0.0)) * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    vertical = np.array([True, True, True, True, False, False, False, False])
    cx, cy = np.where(vertical, edge, h), np.where(vertical, h, edge)
    low = np.where(vertical, y0[:, None], x0[:, None])
    high = np.where(vertical, y1[:, None], x1[:, None])
    along = np.where(vertical, cy, cx)
    crosses = (h2 >= 0) & (along >= low) & (along <= high) & _on_arc(*q, cx, cy)
    return np.where(np.any(crosses, axis=-1), 0.0, best)


def _circle_point(px: FloatArray, py: FloatArray, circle: FloatArray) -> FloatArray:
    return np.maximum(np.hypot(px - circle[:, 0], py - circle[:, 1]) - circle[:, 2], 0.0)


def _circle_segment(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, circle: FloatArray
                    ) -> FloatArray:
    d = _point_segment(circle[:, 0], circle[:, 1], ax, ay, bx - ax, by - ay)
    return np.maximum(d - circle[:, 2], 0.0)


def _circle_arc(qx: FloatArray, qy: FloatArray, sweep: FloatArray, circle: FloatArray) -> FloatArray:
    cx, cy, cr = circle.T
    ex, ey = _arc_end(qx, qy, sweep)
    ends = np.minimum(np.hypot(qx - cx, qy - cy), np.hypot(ex - cx, ey - cy))
    radial = np.abs(np.hypot(qx, qy) - np.hypot(cx, cy))
    d = np.where(_on_arc(qx, qy, ex, ey, sweep, cx, cy), np.minimum(radial, ends), ends)
    return np.maximum(d - cr, 0.0)


def _by_part(part: IntArray, parts: FootprintParts, rect_fn: Callable[..., FloatArray],
             circle_fn: Callable[..., FloatArray], *values: FloatArray) -> FloatArray:
    """``rect_fn(*values, rectangle index)`` on the elements whose part is a rectangle,
    ``circle_fn(*values, circle index)`` on the circles'."""
    out = np.empty(part.shape)
    count = len(parts.rect)
    for rows, fn, offset in ((np.flatnonzero(part < count), rect_fn, 0),
                             (np.flatnonzero(part >= count), circle_fn, count)):
        if rows.size:
            out[rows] = fn(*(v[rows] for v in values), part[rows] - offset)
    return out


def _place(px: FloatArray, py: FloatArray, part: IntArray, parts: FootprintParts) -> FloatArray:
    """Distances ``(M,)`` from body-frame points to their parts."""
    return _by_part(part, parts, lambda x, y, i: _rect_point(x, y, *parts.rect[i].T),
                    lambda x, y, i: _circle_point(x, y, parts.circle[i]), px, py)


def _drive(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, part: IntArray,
           parts: FootprintParts) -> FloatArray:
    """Distances ``(M,)`` from body-frame segments ``a → b`` to their parts."""
    return _by_part(part, parts,
                    lambda ax, ay, bx, by, i: _rect_segment(ax, ay, bx, by, parts.rect[i], parts.corner_x[i],
                                                              parts.corner_y[i]),
                    lambda ax, ay, bx, by, i: _circle_segment(ax, ay, bx, by, parts.circle[i]), ax, ay, bx, by)


def _turn(qx: FloatArray, qy: FloatArray, sweep: FloatArray, part: IntArray, parts: FootprintParts) -> FloatArray:
    """Distances ``(M,)`` from the arcs of body-frame points (the rover turning by ``sweep``) to
    their parts."""
    return _by_part(part, parts,
                    lambda x, y, turn, i: _rect_arc(x, y, turn, parts.rect[i], parts.direction_x[i],
                                                       parts.direction_y[i]),
                    lambda x, y, turn, i: _circle_arc(x, y, turn, parts.circle[i]), qx, qy, sweep)


def _body(centres: FloatArray, position: FloatArray, yaw: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Disk centres ``(M, 2)`` in the body frame of the poses ``(position (M, 2), yaw (M,))``."""
    ox, oy = centres[:, 0] - position[:, 0], centres[:, 1] - position[:, 1]
    c, s = np.cos(yaw), np.sin(yaw)
    return c * ox + s * oy, c * oy - s * ox


# --- one part per element -------------------------------------------------------------------------

def _turn_and_drive_parts(start: FloatArray, end: FloatArray, yaw: FloatArray, sweep: FloatArray,
                          centres: FloatArray, part: IntArray, parts: FootprintParts) -> FloatArray:
    """Distances ``(M,)`` from disk centres ``(M, 2)`` to one part each over a turn-and-drive
    period (see :func:`turn_and_drive_clearance`); flat ``(M, 2)`` and ``(M,)`` inputs. A turn
    in place is its arc (which holds both samples), a drive its segment, a period with both the
    worse of its two orders, a period with neither the placement."""
    value = np.full(len(part), np.inf)
    turned, moved = sweep != 0, np.any(start != end, axis=-1)
    final = yaw + sweep
    drive = np.flatnonzero(moved | ~turned)  # the drive after a turn (or the placement)
    if drive.size:
        d = drive
        value[d] = _drive(*_body(centres[d], start[d], final[d]), *_body(centres[d], end[d], final[d]),
                          part[d], parts)
    turn = np.flatnonzero(turned)
    if turn.size:
        t = turn
        value[t] = np.minimum(value[t], _turn(*_body(centres[t], start[t], yaw[t]), sweep[t], part[t], parts))
    both = np.flatnonzero(turned & moved)
    if both.size:
        b = both
        qx, qy = _body(centres[b], end[b], yaw[b])
        first = _drive(*_body(centres[b], start[b], yaw[b]), qx, qy, part[b], parts)
        value[b] = np.minimum(value[b], np.minimum(first, _turn(qx, qy, sweep[b], part[b], parts)))
    return value


def _distance_gradient(qx: FloatArray, qy: FloatArray, parts: FootprintParts
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(M,)`` body-frame points → their distances to every part ``(M, P + Q)`` and the
    distances' gradients (unit vectors away from the part; 0 inside it)."""
    x0, x1, y0, y1 = parts.rect.T
    px, py = qx[:, None], qy[:, None]
    rx, ry = px - np.minimum(np.maximum(px, x0), x1), py - np.minimum(np.maximum(py, y0), y1)
    rect = np.hypot(rx, ry)
    if not len(parts.circle):
        scale = np.divide(1.0, rect, out=np.zeros_like(rect), where=rect > 0)
        return rect, rx * scale, ry * scale
    cx, cy = px - parts.circle[:, 0], py - parts.circle[:, 1]
    centre = np.hypot(cx, cy)
    circle = np.maximum(centre - parts.circle[:, 2], 0.0)
    distance = np.concatenate([rect, circle], axis=-1)
    norm = np.concatenate([rect, np.where(circle > 0, centre, 0.0)], axis=-1)
    scale = np.divide(1.0, norm, out=np.zeros_like(norm), where=norm > 0)
    return distance, np.concatenate([rx, cx], axis=-1) * scale, np.concatenate([ry, cy], axis=-1) * scale


def _group_min(values: FloatArray, group: IntArray) -> FloatArray:
    """Each element's smallest value over its group (``group`` sorted)."""
    starts = np.empty(len(group), dtype=bool)
    starts[0] = True
    np.not_equal(group[1:], group[:-1], out=starts[1:])
    first = np.flatnonzero(starts)
    return np.minimum.reduceat(values, first)[np.cumsum(starts) - 1]


def _sweep_lower_bound(f0: FloatArray, slope0: FloatArray, f1: FloatArray, slope1: FloatArray,
                       curvature: FloatArray) -> FloatArray:
    """A lower bound on ``f`` over ``τ ∈ [0, 1]`` from its values and slopes at the ends, for an
    ``f`` with ``f + curvature·τ²/2`` convex (all arrays broadcast).

    ``h = f + κτ²/2`` lies above its tangents ``T0`` at 0 and ``T1`` at 1; split ``[0, 1]`` at
    any ``τ*``: on each side ``f ≥ T − κτ²/2``, concave, so it is smallest at the side's ends.
    The best split is where the tangents cross (``T0`` above ``T1`` before it, below after),
    clipped to ``[0, 1]``; where the bound is ``≥ min(f0, f1)``, the smallest value over the
    period is a sample's.
    """
    h1, h_slope1 = f1 + 0.5 * curvature, slope1 + curvature
    gap = h_slope1 - slope0  # ≥ 0 for a convex h, up to rounding
    with np.errstate(over="ignore"):  # a tiny gap: the tangents cross far outside [0, 1]
        ratio = np.divide(h1 - h_slope1 - f0, -gap, out=np.zeros_like(gap), where=gap > 0)
    cross = np.where(gap > 0, np.clip(ratio, 0.0, 1.0), np.where(f0 + slope0 >= h1, 1.0, 0.0))
    tangents = np.minimum(f0 + slope0 * cross, h1 + h_slope1 * (cross - 1.0)) - 0.5 * curvature * cross * cross
    return np.minimum(np.minimum(f0, f1), tangents)


def _along_x(q0x: FloatArray, q0y: FloatArray, q1x: FloatArray, q1y: FloatArray, parts: FootprintParts
             ) -> FloatArray:
    """Distances ``(M, P + Q)`` from body-frame segments parallel to the x axis (``q0y ≈ q1y``:
    a drive along the heading) to every part: the gaps along x and y of two boxes."""
    low, high = np.minimum(q0x, q1x)[:, None], np.maximum(q0x, q1x)[:, None]
    y = 0.5 * (q0y + q1y)[:, None]
    x0, x1, y0, y1 = parts.rect.T
    rect = np.hypot(np.maximum(np.maximum(x0 - high, low - x1), 0.0), np.maximum(np.maximum(y0 - y, y - y1), 0.0))
    if not len(parts.circle):
        return rect
    cx, cy, cr = parts.circle.T
    circle = np.maximum(np.hypot(np.maximum(np.maximum(cx - high, low - cx), 0.0), cy - y) - cr, 0.0)
    return np.concatenate([rect, circle], axis=-1)


def _bounded(s: FloatArray, e: FloatArray, yaw: FloatArray, sweep: FloatArray, c: FloatArray, q0x: FloatArray,
             q0y: FloatArray, dx: FloatArray, dy: FloatArray, radius_m: float, threshold: FloatArray,
             group: IntArray | None, parts: FootprintParts) -> FloatArray:
    """The general case of :func:`turn_and_drive_clearance_below` (turns, and drives that are
    not along the heading; ``q0`` the disk centre and ``(dx, dy)`` the rover's displacement,
    backwards, in the body frame of the first sample): ``(M, P + Q)`` distances, exact where
    they may matter."""
    m = len(s)
    q1x, q1y = _body(c, e, yaw + sweep)
    f0, g0x, g0y = _distance_gradient(q0x, q0y, parts)
    f1, g1x, g1y = _distance_gradient(q1x, q1y, parts)
    sample = np.minimum(f0, f1)
    threshold = np.minimum(threshold, np.min(sample, axis=-1, initial=np.inf) - radius_m)
    if group is not None and m:
        threshold = _group_min(threshold, group)
    turned, moved = sweep != 0, np.any(s != e, axis=-1)
    # The body-frame centre's velocity per period at each sample: a drive moves it by the
    # rover's displacement, backwards, in the body frame; a turn by δ·(q_y, −q_x).
    v0x, v0y = np.where(turned, sweep * q0y, dx), np.where(turned, -sweep * q0x, dy)
    v1x, v1y = np.where(turned, sweep * q1y, dx), np.where(turned, -sweep * q1x, dy)
    curvature = np.where(turned, sweep * sweep * np.hypot(q0x, q0y), 0.0)[:, None]
    lowest = _sweep_lower_bound(f0, g0x * v0x[:, None] + g0y * v0y[:, None], f1,
                                g1x * v1x[:, None] + g1y * v1y[:, None], curvature)
    both = (turned & moved)[:, None]
    travel = np.hypot(dx, dy)[:, None] + parts.reach_m * np.abs(sweep)[:, None]
    lowest = np.where(both, np.minimum(sample, 0.5 * (f0 + f1 - travel)), lowest)
    # A turn in place keeps the centre at ρ from the reference point: a part is ρ − reach away.
    rho = np.where(turned & ~moved, np.hypot(q0x, q0y), -np.inf)[:, None]
    reachable = rho - (radius_m + parts.reach_m) < threshold[:, None] + BOUND_SLACK_M
    element, part = np.nonzero((lowest < sample) & (lowest - radius_m < threshold[:, None] + BOUND_SLACK_M)
                               & reachable)
    if element.size:
        sample[element, part] = _turn_and_drive_parts(s[element], e[element], yaw[element], sweep[element],
                                                      c[element], part, parts)
    return sample


def turn_and_drive_clearance_below(start: ArrayLike, end: ArrayLike, yaw_rad: ArrayLike, sweep_rad: ArrayLike,
                                   centres: ArrayLike, radius_m: float, threshold_m: ArrayLike,
                                   group: ArrayLike | None = None, shape: Footprint | None = None) -> FloatArray:
    """:func:`turn_and_drive_clearance` where it is below ``threshold_m``, cheaply elsewhere.

    For keeping a running minimum: ``min(result, threshold)`` equals ``min(exact, threshold)``
    element by element, and over each group (``group``: sorted labels, e.g. the rover of each
    element, whose elements' minimum then agrees too). A drive along the heading (the body-frame
    path parallel to the x axis within :data:`ALONG_HEADING_TOL`) is swept exactly at once: the
    gaps of two boxes. Otherwise each part's clearance at the two samples is exact and attained,
    and the period is swept exactly only where a bound leaves open that it dips below both
    samples and below the threshold (lowered to the group's smallest value so far):

    * over a drive, or a turn, the distance from the disk centre (moving in the body frame) to a
      part is ``f(τ)`` with ``f + κτ²/2`` convex: the distance to a convex set is convex, and
      the centre moves along a segment (``κ = 0``) or an arc of radius ``ρ`` through the angle
      ``δ`` (``κ = ρδ²``, its acceleration); the values and slopes at the samples bound it
      (:func:`_sweep_lower_bound`);
    * a period with both (two legs, either order) moves no point of a part farther than
      ``|Δx| + reach·|δ|`` in all, so the clearance is at least the mean of the samples' less
      half that.

    Args:
        start, end: ``(M, 2)`` reference point at the two samples (m).
        yaw_rad, sweep_rad: ``(M,)`` heading at the first sample, signed turn of the period.
        centres: ``(M, 2)`` disk centres (m); ``radius_m`` their radius.
        threshold_m: ``(M,)`` or scalar, e.g. each rover's clearance so far (``inf``: exact).
        group: ``(M,)`` sorted group labels, or None (each element alone).
        shape: the footprint (default :func:`marsnav.rover_spec.footprint`).

    Returns:
        ``(M,)`` clearances (m): exact (up to rounding) where below the threshold, else ``≥``
        both the threshold and the exact value (a clearance the motion attains).
    """
    parts = _parts_of(shape)
    s, e, c = (np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in (start, end, centres))
    m = len(s)
    yaw, sweep = (np.broadcast_to(np.asarray(a, dtype=np.float64), (m,)) for a in (yaw_rad, sweep_rad))
    threshold = np.array(np.broadcast_to(np.asarray(threshold_m, dtype=np.float64), (m,)))
    labels = None if group is None else np.asarray(group)
    value = np.empty(m)
    cos, sin = np.cos(yaw), np.sin(yaw)
    ox, oy, bx, by = c[:, 0] - s[:, 0], c[:, 1] - s[:, 1], s[:, 0] - e[:, 0], s[:, 1] - e[:, 1]
    q0x, q0y = cos * ox + sin * oy, cos * oy - sin * ox  # the disk centre, body frame, first sample
    dx, dy = cos * bx + sin * by, cos * by - sin * bx  # the rover's displacement, backwards, body frame
    along = (sweep == 0) & (np.abs(dy) <= ALONG_HEADING_TOL * np.abs(dx))
    fast = np.flatnonzero(along)
    if fast.size:
        q0x_, q0y_ = q0x[fast], q0y[fast]
        distance = _along_x(q0x_, q0y_, q0x_ + dx[fast], q0y_ + dy[fast], parts)
        value[fast] = np.min(distance, axis=-1, initial=np.inf) - radius_m
        threshold[fast] = np.minimum(threshold[fast], value[fast])
    rest = np.flatnonzero(~along) if fast.size else np.arange(m)
    if rest.size:
        if labels is not None and fast.size:  # the exact drives of a group lower its threshold
            threshold = _group_min(threshold, labels)
        distance = _bounded(s[rest], e[rest], yaw[rest], sweep[rest], c[rest], q0x[rest], q0y[rest], dx[rest],
                            dy[rest], radius_m, threshold[rest], None if labels is None else labels[rest], parts)
        value[rest] = np.min(distance, axis=-1, initial=np.inf) - radius_m
    return value


# --- the whole footprint ---------------------------------------------------------------------------

def _whole(shape_out: tuple[int, ...], parts: FootprintParts,
           distance: Callable[..., FloatArray], points: tuple[FloatArray, ...], scalars: tuple[FloatArray, ...],
           radius: FloatArray) -> FloatArray:
    """``distance(*points, *scalars, part, parts)`` for every part of every element of
    ``shape_out``, the smallest over the parts, less ``radius``."""
    count = len(parts.reach_m)
    m = math.prod(shape_out)
    flat_points = [np.repeat(np.broadcast_to(p, (*shape_out, 2)).reshape(-1, 2), count, axis=0) for p in points]
    flat_scalars = [np.repeat(np.broadcast_to(s, shape_out).reshape(-1), count) for s in scalars]
    part = np.tile(np.arange(count, dtype=np.intp), m)
    d = distance(*flat_points, *flat_scalars, part, parts).reshape(m, count)
    return (np.min(d, axis=-1, initial=np.inf).reshape(shape_out)) - radius


def _arrays(*values: ArrayLike) -> list[FloatArray]:
    return [np.asarray(v, dtype=np.float64) for v in values]


def _check_points(*points: FloatArray) -> None:
    for p in points:
        if p.shape[-1:] != (2,):
            raise ValueError(f"points need a last axis of length 2 (x, y), got shape {p.shape}")


def placement_clearance(position: ArrayLike, yaw_rad: ArrayLike, centres: ArrayLike, radius_m: ArrayLike,
                        shape: Footprint | None = None) -> FloatArray:
    """Clearance (m) of disks from the footprint at one pose.

    Args:
        position: reference point ``(..., 2)``, m.
        yaw_rad: heading ``(...)``.
        centres: disk centres ``(..., 2)``, m.
        radius_m: disk radius, scalar or ``(...)``.
        shape: the footprint (default :func:`marsnav.rover_spec.footprint`).

    Returns:
        ``(...)`` (the broadcast shape): distance from each disk to the footprint, negative where
        they overlap (see the module's definition).
    """
    p, yaw, c, radius = _arrays(position, yaw_rad, centres, radius_m)
    _check_points(p, c)
    shape_out = np.broadcast_shapes(p.shape[:-1], yaw.shape, c.shape[:-1], radius.shape)

    def distance(pos, cen, heading, part, parts):
        return _place(*_body(cen, pos, heading), part, parts)
    return _whole(shape_out, _parts_of(shape), distance, (p, c), (yaw,), radius)


def translation_clearance(start: ArrayLike, end: ArrayLike, yaw_rad: ArrayLike, centres: ArrayLike,
                          radius_m: ArrayLike, shape: Footprint | None = None) -> FloatArray:
    """Smallest clearance (m) while the footprint translates at heading ``yaw_rad`` from
    ``start`` to ``end`` (``(..., 2)`` each); otherwise as :func:`placement_clearance`."""
    s, e, yaw, c, radius = _arrays(start, end, yaw_rad, centres, radius_m)
    _check_points(s, e, c)
    shape_out = np.broadcast_shapes(s.shape[:-1], e.shape[:-1], yaw.shape, c.shape[:-1], radius.shape)

    def distance(a, b, cen, heading, part, parts):
        return _drive(*_body(cen, a, heading), *_body(cen, b, heading), part, parts)
    return _whole(shape_out, _parts_of(shape), distance, (s, e, c), (yaw,), radius)


def rotation_clearance(position: ArrayLike, yaw_rad: ArrayLike, sweep_rad: ArrayLike, centres: ArrayLike,
                       radius_m: ArrayLike, shape: Footprint | None = None) -> FloatArray:
    """Smallest clearance (m) while the footprint turns in place about the reference point
    ``position`` from heading ``yaw_rad`` to ``yaw_rad + sweep_rad``, the way the sign of
    ``sweep_rad`` says (positive: counter-clockwise; any magnitude); otherwise as
    :func:`placement_clearance`."""
    p, yaw, sweep, c, radius = _arrays(position, yaw_rad, sweep_rad, centres, radius_m)
    _check_points(p, c)
    shape_out = np.broadcast_shapes(p.shape[:-1], yaw.shape, sweep.shape, c.shape[:-1], radius.shape)

    def distance(pos, cen, heading, turn, part, parts):
        return _turn(*_body(cen, pos, heading), turn, part, parts)
    return _whole(shape_out, _parts_of(shape), distance, (p, c), (yaw, sweep), radius)


def turn_and_drive_clearance(start: ArrayLike, end: ArrayLike, yaw_rad: ArrayLike, sweep_rad: ArrayLike,
                             centres: ArrayLike, radius_m: ArrayLike, shape: Footprint | None = None
                             ) -> FloatArray:
    """Smallest clearance (m) over one period of a turn-or-drive unicycle that went from
    ``(start, yaw_rad)`` to ``(end, yaw_rad + sweep_rad)``: a turn in place, a drive, or both in
    either order (turn then drive, or drive then turn: the worse of the two counts).

    Shapes as :func:`placement_clearance` (``start``, ``end`` ``(..., 2)``; ``yaw_rad``,
    ``sweep_rad`` ``(...)``). A period that only drives costs one translation; the turns are
    computed only where ``sweep_rad != 0``, both orders only where the rover also moved.
    """
    s, e, yaw, sweep, c, radius = _arrays(start, end, yaw_rad, sweep_rad, centres, radius_m)
    _check_points(s, e, c)
    shape_out = np.broadcast_shapes(s.shape[:-1], e.shape[:-1], yaw.shape, sweep.shape, c.shape[:-1],
                                    radius.shape)
    parts = _parts_of(shape)

    def distance(a, b, cen, heading, turn, part, parts_):
        return _turn_and_drive_parts(a, b, heading, turn, cen, part, parts_)
    return _whole(shape_out, parts, distance, (s, e, c), (yaw, sweep), radius)
