"""The rules of one step, as pure functions shared by every fidelity.

Every function accepts one rover (``position`` of shape ``(2,)``, ``boulders`` of shape
``(k, 2)``) or a batch (``(N, 2)`` and ``(N, k, 2)``) and broadcasts over the leading axis, so the
single env, the batched env, the safety filter, the campaigns and the ROS nodes apply the very
same arithmetic.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.config import EnvConfig, RewardConfig

FloatArray = NDArray[np.float64]


class Event(IntEnum):
    """Why an episode ended (``NONE`` while it runs). Precedence is the numeric order."""

    NONE = 0
    COLLISION = 1
    OUT_OF_BOUNDS = 2
    REACHED_TARGET = 3
    TIMEOUT = 4

    @property
    def label(self) -> str:
        """The name used in ``info["event"]`` and in campaign results."""
        return self.name.lower()


EVENT_LABELS: tuple[str, ...] = tuple(e.label for e in Event)


def nearest_obstacle(
    position: ArrayLike, boulders: ArrayLike, boulder_radius: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Distance from the rover centre to the nearest boulder edge, and the unit direction to it.

    Args:
        position: rover centre, shape ``(2,)`` or ``(N, 2)``, metres.
        boulders: boulder centres, shape ``(k, 2)`` or ``(N, k, 2)``, metres, ``k >= 1``.
        boulder_radius: boulder radius in metres.

    Returns:
        ``(distance_to_edge, unit_direction)`` with shapes ``()`` and ``(2,)`` (or ``(N,)`` and
        ``(N, 2)``). The direction points from the rover centre to the nearest boulder centre;
        where the rover sits exactly on a centre it is ``(1, 0)`` by convention (never NaN).
    """
    position = np.asarray(position, dtype=np.float64)
    boulders = np.asarray(boulders, dtype=np.float64)
    if position.shape[-1:] != (2,) or boulders.ndim != position.ndim + 1 or boulders.shape[-1] != 2:
        raise ValueError(
            "nearest_obstacle expects position (2,) with boulders (k, 2), or (N, 2) with "
            f"(N, k, 2); got {position.shape} and {boulders.shape}"
        )
    if boulders.shape[-2] == 0:
        raise ValueError("nearest_obstacle needs at least one boulder (got k = 0)")
    offsets = boulders - position[..., None, :]
    distances = np.hypot(offsets[..., 0], offsets[..., 1])
    nearest = np.argmin(distances, axis=-1)
    centre_distance = np.take_along_axis(distances, nearest[..., None], axis=-1)[..., 0]
    offset = np.take_along_axis(offsets, nearest[..., None, None], axis=-2)[..., 0, :]
    safe = centre_distance > 0
    scale = np.where(safe, 1.0 / np.where(safe, centre_distance, 1.0), 0.0)
    direction = offset * scale[..., None]
    direction[..., 0] = np.where(safe, direction[..., 0], 1.0)
    return centre_distance - boulder_radius, direction


def unit_direction(action: ArrayLike, name: str = "action") -> FloatArray:
    """Normalise a policy output to a unit direction; a zero vector means "stay".

    Shape ``(2,)`` or ``(N, 2)``. Raises ``ValueError`` naming ``name`` for non-finite input.
    """
    action = np.asarray(action, dtype=np.float64)
    if action.shape[-1:] != (2,):
        raise ValueError(f"{name} must have a last axis of length 2 (ux, uy), got shape {action.shape}")
    if not np.all(np.isfinite(action)):
        raise ValueError(f"{name} must be finite, got {action!r}")
    # Scale by the largest component first: hypot and 1/norm lose all precision (or overflow)
    # for subnormal actions, and a policy's output is not ours to trust.
    peak = np.max(np.abs(action), axis=-1, keepdims=True)
    scaled = np.divide(action, peak, out=np.zeros_like(action), where=peak > 0)
    norm = np.hypot(scaled[..., 0], scaled[..., 1])[..., None]
    return np.divide(scaled, norm, out=np.zeros_like(action), where=peak > 0)


def advance(position: ArrayLike, velocity: ArrayLike, dt: float) -> FloatArray:
    """The dynamics ``x' = x + w·Δt`` (``w = v·u`` without a filter, ``w*`` with one)."""
    return np.asarray(position, dtype=np.float64) + np.asarray(velocity, dtype=np.float64) * dt


def in_target(position: ArrayLike, target: ArrayLike, half_size: float = 1.0) -> NDArray[np.bool_]:
    """True where the rover centre lies in the closed target square (its corners count)."""
    delta = np.abs(np.asarray(position, dtype=np.float64) - np.asarray(target, dtype=np.float64))
    return np.max(delta, axis=-1) <= half_size


def distance_to_target_square(position: ArrayLike, target: ArrayLike, half_size: float = 1.0) -> FloatArray:
    """Euclidean distance from the rover centre to the closed target square (0 inside)."""
    delta = np.abs(np.asarray(position, dtype=np.float64) - np.asarray(target, dtype=np.float64))
    outside = np.maximum(delta - half_size, 0.0)
    return np.hypot(outside[..., 0], outside[..., 1])


def hits_boulder(position: ArrayLike, boulders: ArrayLike, config: EnvConfig) -> NDArray[np.bool_]:
    """True where ``‖x − c‖ − r < clearance`` for some boulder (exactly at the limit is safe)."""
    position = np.asarray(position, dtype=np.float64)
    boulders = np.asarray(boulders, dtype=np.float64)
    if boulders.shape[-2] == 0:
        return np.zeros(position.shape[:-1], dtype=bool)
    offsets = boulders - position[..., None, :]
    distances = np.hypot(offsets[..., 0], offsets[..., 1])
    return np.any(distances - config.boulder_radius_m < config.clearance_m, axis=-1)


def out_of_bounds(position: ArrayLike, config: EnvConfig) -> NDArray[np.bool_]:
    """True where the rover centre has left the closed map ``[0, map_size]²``."""
    position = np.asarray(position, dtype=np.float64)
    return np.any((position < 0.0) | (position > config.map_size_m), axis=-1)


def classify(
    position: ArrayLike, target: ArrayLike, boulders: ArrayLike, steps: ArrayLike, config: EnvConfig
) -> NDArray[np.int64]:
    """The :class:`Event` after a move, in the precedence collision, out_of_bounds,
    reached_target, then timeout once ``steps >= max_steps`` (``steps`` counts moves made)."""
    events = np.full(np.shape(steps), Event.NONE, dtype=np.int64)
    events = np.where(np.asarray(steps) >= config.max_steps, Event.TIMEOUT, events)
    events = np.where(in_target(position, target, config.target_half_size_m), Event.REACHED_TARGET, events)
    events = np.where(out_of_bounds(position, config), Event.OUT_OF_BOUNDS, events)
    events = np.where(hits_boulder(position, boulders, config), Event.COLLISION, events)
    return events


def observe(position: ArrayLike, target: ArrayLike, boulders: ArrayLike, config: EnvConfig) -> NDArray[np.float32]:
    """The observation ``[x, y, xT, yT, d, dx, dy]`` as float32, shape ``(7,)`` or ``(N, 7)``."""
    position = np.asarray(position, dtype=np.float64)
    distance, direction = nearest_obstacle(position, boulders, config.boulder_radius_m)
    return observation(position, target, distance, direction)


def observation(position: ArrayLike, target: ArrayLike, distance: ArrayLike, direction: ArrayLike
                ) -> NDArray[np.float32]:
    """Assemble ``[x, y, xT, yT, d, dx, dy]`` from a :func:`nearest_obstacle` result already at
    hand (the batched rollouts compute it once per step for both clearance and observation)."""
    position = np.asarray(position, dtype=np.float64)
    target = np.broadcast_to(np.asarray(target, dtype=np.float64), position.shape)
    distance = np.asarray(distance, dtype=np.float64)
    return np.concatenate([position, target, distance[..., None], direction], axis=-1).astype(np.float32)


def reward(
    previous_position: ArrayLike,
    position: ArrayLike,
    target: ArrayLike,
    events: ArrayLike,
    correction_norm: ArrayLike,
    config: EnvConfig,
    weights: RewardConfig,
) -> FloatArray:
    """Reward of one step.

    Why each term:

    * **progress** ``(D(x) − D(x')) / (v·Δt)`` with ``D`` the distance to the target square: dense
      shaping that is potential-based (Ng et al. 1999) up to the discount, so it guides learning
      without rewarding detours; a full step straight at the target earns 1.
    * **step penalty**: every step costs a little, so the fastest route is the best one, and
      standing still (zero action) is never a way to farm reward.
    * **success bonus / collision and out-of-bounds penalties**: the terminal outcomes the
      assignment cares about, each worth many steps, so risk is never worth a shortcut.
    * **correction penalty** ``‖w* − w_nom‖ / v`` (only with a safety filter in the loop): the
      policy should plan its own clearance, so the filter rarely has to act in deployment.
    """
    events = np.asarray(events)
    half = config.target_half_size_m
    progress = (distance_to_target_square(previous_position, target, half)
                - distance_to_target_square(position, target, half)) / config.step_length_m
    value = weights.progress * progress - weights.step_penalty
    value = value - weights.correction_penalty * np.asarray(correction_norm, dtype=np.float64) / config.speed_m_s
    value = value + np.where(events == Event.REACHED_TARGET, weights.success_bonus, 0.0)
    value = value - np.where(events == Event.COLLISION, weights.collision_penalty, 0.0)
    value = value - np.where(events == Event.OUT_OF_BOUNDS, weights.out_of_bounds_penalty, 0.0)
    return value


def segment_distance(start: ArrayLike, end: ArrayLike, points: ArrayLike) -> FloatArray:
    """Distance (m) of each of ``points`` to the straight segment ``start → end`` (not its line).

    Shapes: ``start``, ``end`` ``(2,)`` or ``(N, 2)``; ``points`` ``(k, 2)`` or ``(N, k, 2)``;
    the result ``(k,)`` or ``(N, k)``. A zero-length segment is its point.
    """
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    seg = (end - start)[..., None, :]
    rel = points - start[..., None, :]
    length2 = np.sum(seg * seg, axis=-1)
    t = np.clip(np.sum(rel * seg, axis=-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    closest = rel - t[..., None] * seg
    return np.hypot(closest[..., 0], closest[..., 1])


def segment_clearance(start: ArrayLike, end: ArrayLike, boulders: ArrayLike, boulder_radius: float = 1.0) -> FloatArray:
    """Smallest distance from the straight segment ``start → end`` to a boulder edge (m).

    The assignment judges safety at the 1 Hz samples; this is the continuous check between two
    samples. Shapes as :func:`nearest_obstacle` (``start`` and ``end`` alike).
    """
    return edge_clearance(segment_distance(start, end, boulders), boulder_radius)


def edge_clearance(centre_distances: ArrayLike, boulder_radius: float = 1.0) -> FloatArray:
    """Smallest distance to a boulder edge (m) from the distances ``(..., k)`` to the ``k``
    boulder centres (of a point, or of a segment: :func:`segment_distance`)."""
    return np.min(np.asarray(centre_distances, dtype=np.float64), axis=-1) - boulder_radius
