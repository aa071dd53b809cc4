"""The pocket rule: out of the dead end between a guarded disk and the map's edge.

A boulder closer to a wall than its guarded radius plus the wall margin closes the gap between
its guarded disk and the wall-margin band. A rover that follows the wall towards a target beyond
such a boulder meets the disk where the two barriers form a corner: the nominal velocity points
into the corner, the filter's projection of it is zero, and the rover waits there until the
episode times out (no policy output of that kind ever moves it).

The rule: while the rover is near such a disk, on the wall's side of the disk's centre, and the
nominal velocity has a component towards the closed gap, replace the nominal by full speed along
the disk's tangent *away from the wall*. Past the disk's centre line the policy's own direction,
projected by the filter onto the disk's tangent, carries the rover over the far side.

The rule changes only the nominal velocity, before the filter. Every guarantee of the filter
holds for any nominal (forward invariance, ``‖w*‖ ≤ v``, feasibility), so the rule keeps the
proof; and the tangent it asks for already satisfies the disk's row (``pᵀt = 0 ≥ −γh``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from marsnav.safety.barriers import WALL_NORMALS, wall_barrier
from marsnav.safety.cbf_filter import CBFFilter

FloatArray = NDArray[np.float64]


def escape_pockets(position: FloatArray, boulders: FloatArray, w_nom: FloatArray, guarded_radius_m: float,
                   wall_margin_m: float, map_size_m: float, near_m: float) -> FloatArray:
    """``w_nom`` with the pocket rule applied, batched: ``position (N, 2)``, ``boulders (N, k, 2)``,
    ``w_nom (N, 2)`` (m, m/s). ``near_m``: how close to the guarded circle the rule acts (m)."""
    w = np.array(w_nom, dtype=np.float64, copy=True)
    if boulders.shape[1] == 0:
        return w
    # Cheap screens first (the rule concerns a few rovers in a thousand). Squared distances pick
    # the rovers within reach of some disk (a superset: the bound is widened by 1e-12); on those
    # alone, the exact test: a rover near a disk that reaches into some wall's margin band.
    offset = position[:, None, :] - boulders
    reach_m = (guarded_radius_m + near_m) * (1.0 + 1e-12)
    candidates = np.flatnonzero(np.any(np.einsum("nkj,nkj->nk", offset, offset) < reach_m * reach_m, axis=1))
    if candidates.size == 0:
        return w
    near_boulders = boulders[candidates]
    closes = np.any(wall_barrier(near_boulders, map_size_m, wall_margin_m) < guarded_radius_m, axis=-1)
    gap = np.hypot(offset[candidates, :, 0], offset[candidates, :, 1]) - guarded_radius_m
    rows = candidates[np.any(closes & (gap < near_m), axis=1)]
    if rows.size:
        w[rows] = _escape(position[rows], boulders[rows], w[rows], guarded_radius_m, wall_margin_m,
                          map_size_m, near_m)
    return w


def _escape(position: FloatArray, boulders: FloatArray, w: FloatArray, guarded_radius_m: float,
            wall_margin_m: float, map_size_m: float, near_m: float) -> FloatArray:
    """The rule itself, for the rows the screen kept (``w`` is modified and returned)."""
    speed = np.hypot(w[:, 0], w[:, 1])
    p = position[:, None, :] - boulders  # (N, k, 2) from each boulder centre to the rover
    gap_to_circle = np.hypot(p[..., 0], p[..., 1]) - guarded_radius_m
    # Height above each wall's margin line (the wall barrier) of each boulder centre and the rover.
    centre_heights = wall_barrier(boulders, map_size_m, wall_margin_m)  # (N, k, 4)
    rover_heights = wall_barrier(position, map_size_m, wall_margin_m)  # (N, 4)
    for wall, normal in enumerate(WALL_NORMALS):
        centre_height, rover_height = centre_heights[..., wall], rover_heights[:, wall]
        closed = centre_height < guarded_radius_m  # the disk reaches into the margin band
        wall_side = rover_height[:, None] < centre_height
        near = gap_to_circle < near_m
        # Tangent of the disk at the rover, the one pointing away from the wall.
        tangent = np.stack([-p[..., 1], p[..., 0]], axis=-1)
        tangent = np.where((tangent @ normal)[..., None] < 0, -tangent, tangent)
        norm = np.hypot(tangent[..., 0], tangent[..., 1])
        unit = tangent / np.where(norm > 0, norm, 1.0)[..., None]
        # The closed gap lies along the wall, on the side of the rover where the disk meets it.
        along = -(p - (p @ normal)[..., None] * normal)  # rover → the disk's foot point, along the wall
        into_gap = np.einsum("nj,nkj->nk", w, along) > 0
        acts = closed & wall_side & near & into_gap & (norm > 0)
        rows, which = np.nonzero(acts)
        if rows.size:
            # Where several disks qualify, the nearest one's tangent (its corner is the one met).
            order = np.argsort(gap_to_circle[rows, which], kind="stable")[::-1]
            rows, which = rows[order], which[order]
            w[rows] = speed[rows, None] * unit[rows, which]
    return w


@dataclass(frozen=True)
class PocketRule:
    """:func:`escape_pockets` with the numbers of one filter's barriers (m).

    Build it with :meth:`for_filter`: the pockets are where *that filter's* disk and wall rows
    meet, so the rule must use exactly the radius and margin its barriers use.
    """

    radius_m: float
    """The guarded disk's radius the barriers use."""
    wall_margin_m: float
    """The wall margin the barriers use."""
    map_size_m: float
    """Side of the square map."""
    near_m: float
    """How close to the guarded circle the rule acts."""

    @classmethod
    def for_filter(cls, safety_filter: CBFFilter, near_m: float) -> PocketRule:
        """The rule for a :class:`marsnav.safety.CBFFilter`'s barriers."""
        return cls(radius_m=safety_filter.barrier_radius_m, wall_margin_m=safety_filter.barrier_wall_margin_m,
                   map_size_m=safety_filter.map_size_m, near_m=near_m)

    def apply(self, position: FloatArray, boulders: FloatArray, w_nom: FloatArray) -> FloatArray:
        """``w_nom`` with the rule applied (shapes of :func:`escape_pockets`)."""
        return escape_pockets(position, boulders, w_nom, self.radius_m, self.wall_margin_m,
                              self.map_size_m, self.near_m)
