"""Scenarios: where the rover starts, where the target is, where the boulders are.

Placement follows the assignment: centres uniform in ``[m, L − m]²``, the target
more than 12.5 m from the start, every boulder more than 6.8 m from every other boulder, the
target and the start (centre to centre). Sampling is batched rejection sampling in numpy with a
bounded budget: one rule serves the single env (``n = 1``), the batched env's auto-resets and the
campaigns (``n`` in the millions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.config import DEFAULT_CONFIG, EnvConfig, quote

# Densest packing of equal disks in the plane (hexagonal), used for a fail-fast feasibility bound.
_HEX_PACKING_DENSITY = math.pi / (2.0 * math.sqrt(3.0))


@dataclass(frozen=True, eq=False)
class Scenario:
    """One episode's layout, in metres: ``rover`` (2,), ``target`` (2,), ``boulders`` (k, 2)."""

    rover: NDArray[np.float64]
    target: NDArray[np.float64]
    boulders: NDArray[np.float64]

    def __init__(self, rover: ArrayLike, target: ArrayLike, boulders: ArrayLike) -> None:
        rover_a = _finite_array(rover, "rover", (2,))
        target_a = _finite_array(target, "target", (2,))
        boulders_a = np.asarray(boulders, dtype=np.float64)
        if boulders_a.size == 0:
            boulders_a = boulders_a.reshape(0, 2)
        boulders_a = _finite_array(boulders_a, "boulders", (None, 2))
        for name, value in (("rover", rover_a), ("target", target_a), ("boulders", boulders_a)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def _trusted(cls, rover: NDArray[np.float64], target: NDArray[np.float64],
                 boulders: NDArray[np.float64]) -> Scenario:
        """Copy arrays that are already known to be valid (the batched hot path)."""
        scenario = object.__new__(cls)
        for name, value in (("rover", rover), ("target", target), ("boulders", boulders)):
            value = np.array(value, dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(scenario, name, value)
        return scenario

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return (np.array_equal(self.rover, other.rover) and np.array_equal(self.target, other.target)
                and np.array_equal(self.boulders, other.boulders))

    def __hash__(self) -> int:
        return hash((self.rover.tobytes(), self.target.tobytes(), self.boulders.tobytes()))

    def __repr__(self) -> str:
        return (f"Scenario(rover={self.rover.tolist()}, target={self.target.tolist()}, "
                f"boulders={self.boulders.tolist()})")

    @property
    def num_boulders(self) -> int:
        return int(self.boulders.shape[0])

    def to_dict(self) -> dict[str, Any]:
        return {"rover": self.rover.tolist(), "target": self.target.tolist(),
                "boulders": self.boulders.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        try:
            return cls(data["rover"], data["target"], data["boulders"])
        except KeyError as missing:
            raise ValueError(f"scenario is missing the field {missing}; it needs rover, target "
                             "and boulders") from None

    def violations(self, config: EnvConfig = DEFAULT_CONFIG) -> list[str]:
        """The placement rules this scenario breaks (empty when it is a valid random draw)."""
        problems = []
        lo, hi = config.placement_margin_m, config.map_size_m - config.placement_margin_m
        points = {"rover": self.rover, "target": self.target}
        points.update({f"boulder {i}": b for i, b in enumerate(self.boulders)})
        for name, p in points.items():
            if np.any(p < lo) or np.any(p > hi):
                problems.append(f"{name} {p.tolist()} lies outside [{lo}, {hi}]²")
        if np.linalg.norm(self.rover - self.target) <= config.min_target_distance_m:
            problems.append(f"target is not more than {config.min_target_distance_m} m from the rover")
        names = list(points)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                if ("boulder" in a or "boulder" in b) and (
                        np.linalg.norm(points[a] - points[b]) <= config.min_boulder_separation_m):
                    problems.append(f"{a} and {b} are not more than "
                                    f"{config.min_boulder_separation_m} m apart")
        return problems


def _finite_array(value: ArrayLike, name: str, shape: tuple[int | None, ...]) -> NDArray[np.float64]:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"Scenario.{name} must be numeric, got {quote(value)}") from None
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        want = "(" + ", ".join("k" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"Scenario.{name} must have shape {want}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"Scenario.{name} must be finite, got {quote(array.tolist())}")
    return array


@dataclass(frozen=True)
class ScenarioBatch:
    """``n`` scenarios as arrays: ``rover`` (n, 2), ``target`` (n, 2), ``boulders`` (n, k, 2)."""

    rover: NDArray[np.float64]
    target: NDArray[np.float64]
    boulders: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.rover.shape[0])

    def __getitem__(self, index: int) -> Scenario:
        return Scenario._trusted(self.rover[index], self.target[index], self.boulders[index])

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    @classmethod
    def stack(cls, scenarios: list[Scenario]) -> ScenarioBatch:
        if not scenarios:
            raise ValueError("cannot stack an empty list of scenarios")
        counts = {s.num_boulders for s in scenarios}
        if len(counts) != 1:
            raise ValueError(f"scenarios of a batch need the same number of boulders, got {sorted(counts)}")
        return cls(np.stack([s.rover for s in scenarios]), np.stack([s.target for s in scenarios]),
                   np.stack([s.boulders for s in scenarios]))

    @classmethod
    def concatenate(cls, batches: list[ScenarioBatch]) -> ScenarioBatch:
        return cls(np.concatenate([b.rover for b in batches]), np.concatenate([b.target for b in batches]),
                   np.concatenate([b.boulders for b in batches]))


def packing_problem(config: EnvConfig) -> str | None:
    """Why no packing can place the boulders, or None.

    The packing argument: every boulder lies more than ``s`` (``min_boulder_separation_m``) from
    every other boulder, from the start and from the target, and the target more than
    ``min_target_distance_m`` from the start; so the boulders and the start (and the target too
    when ``min_target_distance_m ≥ s``) are centres more than ``s`` apart, of disjoint disks of
    radius ``s/2``, all inside the placement square grown by ``s/2``. No packing of congruent disks
    in a convex region is denser than the hexagonal one (Fejes Tóth), so more centres than
    ``ρ_hex·(side + s)² / (π s²/4)`` cannot be placed. A necessary condition only: rejection
    sampling runs out of its budget well before it (on the default map it places 10 boulders, not
    11, where the bound allows 20), and then :func:`sample_scenarios` says so.
    """
    k, s = config.num_boulders, config.min_boulder_separation_m
    side = config.map_size_m - 2 * config.placement_margin_m
    points = k + 1 + (1 if config.min_target_distance_m >= s else 0)
    if k >= 1 and s > 0 and points * math.pi * (s / 2) ** 2 > _HEX_PACKING_DENSITY * (side + s) ** 2:
        return (f"cannot place {k} boulders more than {s} m apart (from each other, the start and the "
                f"target) in a {side:g} m square: no packing fits them; lower num_boulders or "
                "min_boulder_separation_m, or enlarge the map")
    return None


def target_problem(config: EnvConfig) -> str | None:
    """Why no target can be placed far enough from any start, or None."""
    side = config.map_size_m - 2 * config.placement_margin_m
    if config.min_target_distance_m >= side * math.sqrt(2):
        return (f"min_target_distance_m={config.min_target_distance_m} exceeds the placement square's "
                f"diagonal ({side * math.sqrt(2):.2f} m); no target can be placed")
    return None


def check_feasible(config: EnvConfig) -> None:
    """Fail fast on a placement that no amount of sampling can satisfy
    (:func:`packing_problem`, :func:`target_problem`)."""
    for problem in (packing_problem(config), target_problem(config)):
        if problem is not None:
            raise ValueError(problem)


def sample_scenarios(rng: np.random.Generator, n: int, config: EnvConfig = DEFAULT_CONFIG) -> ScenarioBatch:
    """Draw ``n`` independent scenarios by batched rejection sampling from ``rng``.

    Objects are placed one after another (start, target, then each boulder); an object is redrawn
    at most ``config.max_placement_tries`` times, after which its whole scenario is redrawn, at
    most ``config.max_placement_restarts`` times. Same ``rng`` state and ``n`` ⇒ same scenarios on
    every machine.

    Raises:
        ValueError: the configuration cannot be satisfied (checked up front where a bound
            proves it, otherwise once the budget is spent).
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    check_feasible(config)
    k = config.num_boulders
    rover = np.empty((n, 2))
    target = np.empty((n, 2))
    boulders = np.empty((n, k, 2))
    pending = np.arange(n)
    for _ in range(config.max_placement_restarts):
        if pending.size == 0:
            break
        ok = _place(rng, rover, target, boulders, pending, config)
        pending = pending[~ok]
    if pending.size:
        raise ValueError(
            f"could not place {k} boulders (separation > {config.min_boulder_separation_m} m, target "
            f"> {config.min_target_distance_m} m from the start) after "
            f"{config.max_placement_restarts} restarts of {config.max_placement_tries} tries per "
            "object; the configuration is too tight, relax it or raise the placement budget"
        )
    return ScenarioBatch(rover, target, boulders)


def sample_scenario(rng: np.random.Generator, config: EnvConfig | None = None, **overrides: Any) -> Scenario:
    """Draw one scenario from ``rng`` (``overrides`` are :class:`EnvConfig` fields)."""
    config = (config or DEFAULT_CONFIG).replace(**overrides) if overrides else (config or DEFAULT_CONFIG)
    return sample_scenarios(rng, 1, config)[0]


def _uniform(rng: np.random.Generator, count: int, config: EnvConfig) -> NDArray[np.float64]:
    lo, hi = config.placement_margin_m, config.map_size_m - config.placement_margin_m
    return rng.uniform(lo, hi, size=(count, 2))


def _place(rng: np.random.Generator, rover: NDArray[np.float64], target: NDArray[np.float64],
           boulders: NDArray[np.float64], rows: NDArray[np.int64], config: EnvConfig) -> NDArray[np.bool_]:
    """One placement attempt for scenarios ``rows``; returns which of them succeeded."""
    m = rows.size
    ok = np.ones(m, dtype=bool)
    rover[rows] = _uniform(rng, m, config)

    def draw(place: NDArray[np.float64], accept) -> None:
        todo = np.flatnonzero(ok)
        for _ in range(config.max_placement_tries):
            if todo.size == 0:
                return
            candidate = _uniform(rng, todo.size, config)
            good = accept(candidate, rows[todo])
            place[rows[todo[good]]] = candidate[good]
            todo = todo[~good]
        ok[todo] = False

    def far(c: NDArray[np.float64], others: NDArray[np.float64], limit: float) -> NDArray[np.bool_]:
        d = others - c[:, None]
        return np.all(d[..., 0] ** 2 + d[..., 1] ** 2 > limit**2, axis=-1)

    draw(target, lambda c, r: far(c, rover[r, None], config.min_target_distance_m))
    for j in range(config.num_boulders):
        def far_enough(c: NDArray[np.float64], r: NDArray[np.int64], j: int = j) -> NDArray[np.bool_]:
            others = np.concatenate([rover[r, None], target[r, None], boulders[r, :j]], axis=1)
            return far(c, others, config.min_boulder_separation_m)

        slot = boulders[:, j]
        draw(slot, far_enough)
        boulders[:, j] = slot
    return ok
