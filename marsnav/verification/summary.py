"""From shard files to numbers: per-row counts, rates, bounds and time relative to the oracle.

The summary is a pure function of the shard arrays (read in episode order), so the same seeds
give the same summary whatever backend ran the shards and however often the campaign was
interrupted and resumed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from marsnav.env.rules import Event
from marsnav.system.config import SystemConfig
from marsnav.verification.oracle import f1_reference_times
from marsnav.verification.spec import Arrays, CampaignSpec, Row
from marsnav.verification.stats import clopper_pearson_upper, ratio_summary, wilson_interval

OUTCOMES = tuple(e.label for e in Event if e != Event.NONE)


class _Document:
    """A frozen result written as one JSON object of ``summary.json``: one key per field, in field
    order; the fields named in ``OPTIONAL`` are left out while None (they exist for some rows)."""

    OPTIONAL: ClassVar[frozenset[str]] = frozenset()

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (a deep copy: the result stays as it is)."""
        return copy.deepcopy({f.name: getattr(self, f.name) for f in dataclasses.fields(self)  # type: ignore[arg-type]
                              if not (f.name in self.OPTIONAL and getattr(self, f.name) is None)})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "campaign summary"):  # noqa: ANN206 - cls
        """The result a JSON object holds; ``ValueError`` naming a missing or unknown key."""
        names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        missing = [n for n in names if n not in data and n not in cls.OPTIONAL]
        unknown = sorted(set(data) - set(names))
        if missing or unknown:
            raise ValueError(f"{source} ({cls.__name__}): " + "; ".join(
                ([f"missing {', '.join(missing)}"] if missing else []) + ([f"unknown {', '.join(unknown)}"] if unknown else [])))
        return cls(**copy.deepcopy({n: data[n] for n in names if n in data}))


@dataclass(frozen=True)
class RowSummary(_Document):
    """The figures of one campaign row (a policy, a filter, a fidelity), as ``summary.json``'s
    ``rows`` hold them. Rates are fractions; ``*_wilson95`` and ``*_cp95_upper`` are the 95 %
    bounds (:mod:`marsnav.verification.stats`); the ``time_over_*`` and clearance entries are
    :func:`~marsnav.verification.stats.ratio_summary` and percentile objects."""

    key: str
    label: str
    policy: str
    fidelity: str
    filter: str
    filter_config: dict[str, Any] | None
    episodes: int
    counts: dict[str, int]
    success_rate: float
    success_wilson95: list[float]
    collision_rate: float
    collision_cp95_upper: float
    collision_depth_m: dict[str, Any]
    time_to_target_s: dict[str, Any]
    time_over_oracle: dict[str, Any]
    min_clearance_m: dict[str, Any]
    min_segment_clearance_m: dict[str, Any]
    interventions_per_episode: float
    episodes_with_intervention: int
    faster_than_oracle: int
    filter_oracle_radius_m: float | None = None
    """Rows with a filter: the radius of the filter's own oracle, and the two figures over it."""
    time_over_filter_oracle: dict[str, Any] | None = None
    faster_than_filter_oracle: int | None = None
    time_over_f1_reference: dict[str, Any] | None = None
    """Rows of the deployed fidelities (F1, F2): time over the F1 reference and lower bound."""
    time_over_f1_lower_bound: dict[str, Any] | None = None
    f1_reference_time_s: dict[str, Any] | None = None
    extra_totals: dict[str, float] | None = None
    """Rows whose plant reports extras (F2's contacts): their sums, and the episodes with any."""
    extra_episodes_nonzero: dict[str, int] | None = None
    footprint_breaches: int | None = None
    """Episodes in which the rover's body touched a boulder (:func:`footprint_breaches`): the
    plan-view footprint swept over the path overlapped a boulder disk (F0, F1), or the physics
    reported a rover–boulder contact (F2). The assignment's rule (``counts["collision"]``) judges
    the reference point only. None in summaries written before the metric existed."""
    footprint_breach_cp95_upper: float | None = None
    """Clopper–Pearson 95 % upper bound on the probability of a footprint breach."""
    min_footprint_clearance_m: dict[str, Any] | None = None
    """Smallest clearance (m) of the plan-view footprint per episode (``min`` and percentiles;
    negative: overlap; F0: the circumradius disk; F2: the kinematic estimate along the physics
    trace, the contacts being what counts)."""

    OPTIONAL: ClassVar[frozenset[str]] = frozenset({
        "filter_oracle_radius_m", "time_over_filter_oracle", "faster_than_filter_oracle",
        "time_over_f1_reference", "time_over_f1_lower_bound", "f1_reference_time_s", "extra_totals",
        "extra_episodes_nonzero", "footprint_breaches", "footprint_breach_cp95_upper",
        "min_footprint_clearance_m"})


@dataclass(frozen=True)
class OracleSummary(_Document):
    """The oracle's own row of ``summary.json`` (``oracle``): every reachable scenario solved at
    the lower bound."""

    key: str
    label: str
    policy: str
    fidelity: str
    filter: str
    episodes: int
    counts: dict[str, int]
    success_rate: float
    success_wilson95: list[float]
    collision_rate: float
    collision_cp95_upper: float
    time_to_target_s: dict[str, Any]
    time_over_oracle: dict[str, Any]
    path_length_m: dict[str, Any]


def chord_factor(radius_m: float, step_m: float) -> float:
    """How much longer than a chord of length ≤ ``step_m`` the arc over it on a circle of radius
    ``radius_m`` can be (≥ 1; 1.00262 for 0.5 m steps on 2 m disks).

    A rover judged at 1 Hz samples can cut a guarded disk between two safe samples by at most
    such a chord; replacing each cut by its arc gives a collision-free path at most this factor
    longer. So a successful episode's path length ``ℓ`` obeys ``ℓ · chord_factor ≥ oracle``; a
    violation means the oracle (or the rollout) is wrong.
    """
    half = min(step_m / (2.0 * radius_m), 1.0)
    theta = 2.0 * math.asin(half)
    return theta * radius_m / step_m if theta > 0 else 1.0


def faster_than_oracle(path_length_m: NDArray[np.float64], oracle_length_m: NDArray[np.float64],
                       factor: float) -> NDArray[np.bool_]:
    """Episodes whose path beats the oracle by more than the 1 Hz chord allowance (and 1 nm)."""
    return path_length_m * factor < oracle_length_m - 1e-9


def footprint_breaches(arrays: Arrays) -> NDArray[np.bool_]:
    """Per episode, whether the rover's body touched a boulder: where the plant reports physical
    contacts (``extra_contacts``, F2's physics) a contact, else the plan-view footprint's
    overlap (``footprint_breach``, :class:`marsnav.loop.tracker.EpisodeBatch`); all False for
    arrays that carry neither."""
    if "extra_contacts" in arrays:
        return np.asarray(arrays["extra_contacts"]) > 0
    if "footprint_breach" in arrays:
        return np.asarray(arrays["footprint_breach"]).astype(bool)
    return np.zeros(np.shape(arrays["event"]), dtype=bool)


def _percentiles(values: NDArray[np.float64], qs: tuple[float, ...]) -> dict[str, float | None]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {f"p{q:g}": None for q in qs}
    return {f"p{q:g}": float(np.percentile(values, q)) for q in qs}


def row_summary(row: Row, arrays: Arrays, oracle: Arrays, spec: CampaignSpec,
                filter_info: dict[str, Any] | None, label: str, filter_oracle: Arrays | None,
                filter_radius_m: float | None, row_config: SystemConfig) -> RowSummary:
    """All figures of one row from its concatenated per-episode arrays.

    ``oracle`` holds the campaign's common oracle routes (the env's rule); for a row with a
    filter, ``filter_oracle`` the routes around that filter's guarded disks (radius
    ``filter_radius_m``): the fastest a rover keeping the filter's clearance can be. Rows of the
    deployed fidelities (F1, F2) also report their time over the F1 reference and lower bound of
    the filter's routes (:func:`marsnav.verification.oracle.f1_reference_times`), with the row's
    own turn rate.
    """
    config = spec.config.env
    oracle_length_m = oracle["oracle_length_m"]
    n = int(arrays["event"].shape[0])
    event = arrays["event"]
    counts = {label_: int(np.sum(event == int(Event[label_.upper()]))) for label_ in OUTCOMES}
    success = event == int(Event.REACHED_TARGET)
    k_success, k_collision = counts["reached_target"], counts["collision"]
    oracle_time = oracle_length_m / config.speed_m_s
    time_s = arrays["time_s"].astype(np.float64)
    ratio = np.where(success, time_s / np.where(oracle_time > 0, oracle_time, np.nan), np.nan)
    factor = chord_factor(spec.oracle_radius, config.step_length_m)
    faster = success & faster_than_oracle(arrays["path_length_m"], oracle_length_m, factor)
    clearance = arrays["min_clearance_m"].astype(np.float64)
    segment = arrays["min_segment_clearance_m"].astype(np.float64)
    low, high = wilson_interval(k_success, n)
    # How deep collisions went (m past the clearance rule at the worst sample): separates a real
    # hit from a touch that rounding put 1e-16 m inside the rule's strict inequality.
    depth = (config.clearance_m - clearance)[event == int(Event.COLLISION)]
    optional: dict[str, Any] = {}
    # Wall-clock extras (F2 reports one per episode) are timing, not results: they differ between
    # identical runs, so they stay in the shard files but out of the summary.
    if filter_oracle is not None and filter_radius_m is not None:
        filter_oracle_length_m = filter_oracle["oracle_length_m"]
        filter_time = filter_oracle_length_m / config.speed_m_s
        optional["filter_oracle_radius_m"] = filter_radius_m
        optional["time_over_filter_oracle"] = ratio_summary(
            np.where(success, time_s / np.where(filter_time > 0, filter_time, np.nan), np.nan))
        optional["faster_than_filter_oracle"] = int(np.sum(success & faster_than_oracle(
            arrays["path_length_m"], filter_oracle_length_m, chord_factor(filter_radius_m, config.step_length_m))))
    if row.fidelity != "F0":
        routes = filter_oracle if filter_oracle is not None else oracle
        reference, lower = f1_reference_times(
            routes["oracle_length_m"], routes["oracle_first_heading_rad"], routes["oracle_arc_turn_rad"],
            config.speed_m_s, config.dt_s, row_config.rover.max_turn_rate_rad_s)
        for key, bound in (("f1_reference", reference), ("f1_lower_bound", lower)):
            optional[f"time_over_{key}"] = ratio_summary(np.where(success, time_s / bound, np.nan))
        optional["f1_reference_time_s"] = ratio_summary(reference[success])
    extras = {name[6:]: arrays[name] for name in sorted(arrays)
              if name.startswith("extra_") and "wall_time" not in name}
    if extras:
        optional["extra_totals"] = {name: float(np.sum(value)) for name, value in extras.items()}
        optional["extra_episodes_nonzero"] = {name: int(np.sum(value != 0)) for name, value in extras.items()}
    k_breach = int(np.sum(footprint_breaches(arrays)))
    optional["footprint_breaches"] = k_breach
    optional["footprint_breach_cp95_upper"] = clopper_pearson_upper(k_breach, n)
    if "min_footprint_clearance_m" in arrays:
        body = arrays["min_footprint_clearance_m"].astype(np.float64)
        optional["min_footprint_clearance_m"] = {"min": float(np.min(body)), **_percentiles(body, (0.1, 1, 50))}
    return RowSummary(
        key=row.key, label=label, policy=row.policy.name, fidelity=row.fidelity, filter=row.filter_kind,
        filter_config=filter_info, episodes=n, counts=counts, success_rate=k_success / n,
        success_wilson95=[low, high], collision_rate=k_collision / n,
        collision_cp95_upper=clopper_pearson_upper(k_collision, n),
        collision_depth_m={"max": float(np.max(depth)) if depth.size else None,
                           "min": float(np.min(depth)) if depth.size else None,
                           "below_1e-9_m": int(np.sum(depth < 1e-9))},
        time_to_target_s=ratio_summary(time_s[success]), time_over_oracle=ratio_summary(ratio),
        min_clearance_m={"min": float(np.min(clearance)), **_percentiles(clearance, (0.1, 1, 50))},
        min_segment_clearance_m={"min": float(np.min(segment)), **_percentiles(segment, (0.1, 1, 50))},
        interventions_per_episode=float(np.mean(arrays["interventions"])),
        episodes_with_intervention=int(np.sum(arrays["interventions"] > 0)),
        faster_than_oracle=int(np.sum(faster)), **optional)


def oracle_row(oracle_length_m: NDArray[np.float64], spec: CampaignSpec) -> OracleSummary:
    """The oracle's own row: every reachable scenario solved at the lower bound."""
    n = int(oracle_length_m.shape[0])
    reachable = np.isfinite(oracle_length_m)
    k = int(np.sum(reachable))
    low, high = wilson_interval(k, n)
    return OracleSummary(
        key="oracle", label=f"oracle (shortest path, R = {spec.oracle_radius:.2f} m)", policy="oracle",
        fidelity="-", filter="-", episodes=n, counts={"reached_target": k, "unreachable": n - k},
        success_rate=k / n, success_wilson95=[low, high], collision_rate=0.0,
        collision_cp95_upper=clopper_pearson_upper(0, n),
        time_to_target_s=ratio_summary(oracle_length_m[reachable] / spec.config.env.speed_m_s),
        time_over_oracle=ratio_summary(np.ones(k)),
        path_length_m=ratio_summary(oracle_length_m[reachable]))


def worst_episodes(arrays: Arrays, count: int = 1) -> list[int]:
    """Indices (within the row) of its worst episodes: collisions first, then footprint breaches
    (:func:`footprint_breaches`), then leaving the map, then timeouts, then the smallest segment
    clearance."""
    severity = {int(Event.OUT_OF_BOUNDS): 2, int(Event.TIMEOUT): 3, int(Event.REACHED_TARGET): 4}
    codes = arrays["event"].astype(np.int64)
    rank = np.full(codes.shape, 4)
    for code, value in severity.items():
        rank[codes == code] = value
    rank[footprint_breaches(arrays)] = 1
    rank[codes == int(Event.COLLISION)] = 0
    order = np.lexsort((arrays["min_segment_clearance_m"], rank))
    return [int(i) for i in order[:count]]
