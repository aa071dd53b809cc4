"""What a campaign runs: policies × filter on/off × fidelities × N seeded scenarios, as data.

Everything here is plain, picklable and JSON-serialisable, so the same description travels to
local worker processes and Ray tasks, is written to ``campaign.json`` and is compared on
``--resume``.

Scenario identity does not depend on sharding: scenario ``i`` of a campaign with seed ``s`` is
row ``i mod B`` of ``sample_scenarios(np.random.default_rng([s, i // B]), B)`` with the fixed
block size ``B`` (:data:`SCENARIO_BLOCK`), whatever the number of episodes, shards or workers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from marsnav.env.config import DEFAULT_CONFIG, EnvConfig

FIDELITIES = ("F0", "F1", "F2")
SCENARIO_BLOCK = 10_000
"""Scenarios per seeded block (fixed: changing it changes which scenarios a seed means)."""
DEFAULT_SHARD_SIZES = {"F0": 10_000, "F1": 10_000, "F2": 20}
"""Episodes per shard (one task, one results file) by fidelity; each divides the block."""

BUILTIN_POLICIES = ("straight_line", "random")
"""Baselines that need no model file."""
LEARNED_POLICIES = {"ppo_nofilter": "models/ppo_nofilter.npz", "ppo_cbf": "models/ppo_cbf.npz"}
"""The shipped learned policies and where they live (relative to the repository root)."""

FILTER_OFF = "off"
FILTER_TRAINING = "training"
"""The CBF filter the learned policy was trained with (its ``metadata["filter"]``)."""
FILTER_ASSIGNMENT = "assignment"
"""``CBFFilter()``: guards the assignment's 2 m (boulder radius + clearance) exactly."""
FILTER_DEPLOYMENT = "deployment"
"""``deployment_filter()``: guards the footprint plus the heading and pose error margin."""


@dataclass(frozen=True)
class PolicySpec:
    """A policy by name: a built-in baseline (``path`` None) or an exported ``.npz``.

    ``sha256`` is the weights' hash from the policy metadata, recorded so that a resumed campaign
    refuses to mix results of two different models under one name.
    """

    name: str
    path: str | None = None
    sha256: str | None = None
    trained_filter: dict[str, Any] | None = None
    """``CBFFilter`` keyword arguments the policy was trained with (None: trained without)."""

    @property
    def learned(self) -> bool:
        return self.path is not None


@dataclass(frozen=True)
class Row:
    """One line of the results table: a policy, a filter choice and a fidelity."""

    policy: PolicySpec
    fidelity: str
    filter_kind: str
    """One of ``off``, ``training``, ``assignment``, ``deployment``."""

    @property
    def key(self) -> str:
        """File-name safe identifier, e.g. ``F0-ppo_cbf-training``."""
        return f"{self.fidelity}-{self.policy.name}-{self.filter_kind}"


def filter_kind_for(policy: PolicySpec, fidelity: str) -> str:
    """The filter a row "with the filter" uses (documented choice, DESIGN.md §7).

    * a learned policy trained with a filter keeps exactly that filter, at every fidelity;
    * otherwise (baselines, the policy trained without a filter): at F0 the assignment's filter
      ``CBFFilter()`` — F0 moves exactly by ``w*``, so guarding the 2 m rule is exact there —
      and at F1/F2 the ``deployment_filter()``, whose margin covers the heading error and the
      footprint of the rover that really turns and drives.
    """
    if policy.trained_filter is not None:
        return FILTER_TRAINING
    return FILTER_ASSIGNMENT if fidelity == "F0" else FILTER_DEPLOYMENT


@dataclass(frozen=True)
class Shard:
    """Episodes ``[lo, hi)`` of one row, or the oracle's lengths when ``row`` is None."""

    row: Row | None
    lo: int
    hi: int
    oracle_radius_m: float | None = None
    """For an oracle shard at a radius other than the campaign's main one (a filter's guarded
    radius); None for rows and for the main oracle."""

    @property
    def key(self) -> str:
        if self.row is not None:
            name = self.row.key
        elif self.oracle_radius_m is None:
            name = "oracle"
        else:
            name = f"oracle_R{self.oracle_radius_m:.6f}"
        return f"{name}__{self.lo:09d}-{self.hi:09d}"

    @property
    def size(self) -> int:
        return self.hi - self.lo


@dataclass(frozen=True)
class CampaignSpec:
    """The complete, reproducible description of a campaign."""

    rows: tuple[Row, ...]
    episodes: int
    seed: int
    config: EnvConfig = DEFAULT_CONFIG
    oracle_radius_m: float | None = None
    """Guarded radius of the oracle's disks; None means the env's ``boulder_radius + clearance``
    (the assignment's safety rule, the same yardstick for every row)."""
    shard_sizes: dict[str, int] = field(default_factory=lambda: dict(DEFAULT_SHARD_SIZES))
    block_size: int = SCENARIO_BLOCK

    def __post_init__(self) -> None:
        if not isinstance(self.episodes, int) or self.episodes < 1:
            raise ValueError(f"episodes must be a positive integer, got {self.episodes!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not self.rows:
            raise ValueError("a campaign needs at least one row (policy × filter × fidelity)")
        keys = [r.key for r in self.rows]
        if len(set(keys)) != len(keys):
            raise ValueError(f"duplicate campaign rows: {sorted(k for k in keys if keys.count(k) > 1)}")
        for row in self.rows:
            if row.fidelity not in FIDELITIES:
                raise ValueError(f"unknown fidelity {row.fidelity!r}; choose from {FIDELITIES}")
            size = self.shard_sizes.get(row.fidelity)
            if not isinstance(size, int) or size < 1 or self.block_size % size:
                raise ValueError(f"shard size for {row.fidelity} must be a positive divisor of the "
                                 f"scenario block ({self.block_size}), got {size!r}")

    @property
    def oracle_radius(self) -> float:
        return self.config.guarded_radius_m if self.oracle_radius_m is None else self.oracle_radius_m

    def shards(self, filter_radii: tuple[float, ...] = ()) -> list[Shard]:
        """Every task of the campaign: oracle blocks first (the main radius, then each filter
        radius in ``filter_radii`` that differs from it), then each row's shards in order."""
        blocks = range(0, self.episodes, self.block_size)
        out = [Shard(None, lo, min(lo + self.block_size, self.episodes)) for lo in blocks]
        for radius in sorted(set(filter_radii) - {self.oracle_radius}):
            out += [Shard(None, lo, min(lo + self.block_size, self.episodes), radius) for lo in blocks]
        for row in self.rows:
            size = self.shard_sizes[row.fidelity]
            out += [Shard(row, lo, min(lo + size, self.episodes)) for lo in range(0, self.episodes, size)]
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON form: the exact configuration (compared on ``--resume``)."""
        return {
            "episodes": self.episodes,
            "seed": self.seed,
            "scenario_seeding": (f"scenario i = sample_scenarios(numpy.random.default_rng([seed, i // "
                                 f"{self.block_size}]), {self.block_size})[i % {self.block_size}]"),
            "block_size": self.block_size,
            "shard_sizes": dict(sorted(self.shard_sizes.items())),
            "oracle_radius_m": self.oracle_radius,
            "env_config": self.config.to_dict(),
            "rows": [{"key": r.key, "fidelity": r.fidelity, "filter": r.filter_kind,
                      "policy": asdict(r.policy)} for r in self.rows],
        }
