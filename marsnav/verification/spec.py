"""What a campaign runs: policies × filter on/off × fidelities × N seeded scenarios, as data.

Everything here is plain, picklable and JSON-serialisable, so the same description travels to
local worker processes and Ray tasks, is written to ``campaign.json`` and is compared on
``--resume``.

Scenario identity does not depend on sharding: scenario ``i`` of a campaign with seed ``s`` is
row ``i mod B`` of ``sample_scenarios(np.random.default_rng([s, i // B]), B)`` with the fixed
block size ``B`` (:data:`SCENARIO_BLOCK`), whatever the number of episodes, shards or workers.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, overload

from numpy.typing import NDArray

from marsnav.compose.factory import FIDELITIES
from marsnav.env.config import quote
from marsnav.env.observation import ASSIGNMENT_OBSERVATION, reads_heading
from marsnav.system.config import SystemConfig
from marsnav.system.safety_settings import conservative_config

Arrays = dict[str, NDArray[Any]]
"""A shard's results: per-episode arrays by name."""
SCENARIO_BLOCK = 10_000
"""Scenarios per seeded block (fixed: changing it changes which scenarios a seed means)."""
DEFAULT_SHARD_SIZES = {"F0": 10_000, "F1": 10_000, "F2": 20, "F2-dart": 20}
"""Episodes per shard (one task, one results file) by fidelity; each divides the block."""
MAX_EPISODES = 10_000_000
"""The largest campaign, in scenarios per row. The summary holds one row's per-episode arrays at
a time (about 60 B an episode, 600 MB at this bound) beside each oracle's (24 B an episode), and
the figures every row's; ten times the largest campaign the project runs (10⁶ at F0 and F1).
Shard file names hold episode numbers in 9 digits."""
MAX_SHARDS = 100_000
"""The most shards (files in ``shards/``, each checked on ``--resume``) a campaign may have:
10⁷ episodes at F0 are 1000 per row; beyond this, raise ``--shard-size``."""
POLICY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""What a policy's name may be: it is part of every shard's file name (``F0-NAME-off__…``), so
no ``/``, no leading ``.`` and at most 64 characters (a file name has 255 bytes)."""


def check_policy_name(name: str) -> None:
    """``ValueError`` unless ``name`` matches :data:`POLICY_NAME` (so no shard path leaves the
    campaign folder)."""
    if not isinstance(name, str) or POLICY_NAME.fullmatch(name) is None:
        raise ValueError(f"policy name {quote(name)} is not a name: use 1 to 64 letters, digits, '_', "
                         "'-' or '.', starting with a letter or digit (it names the shard files)")

BUILTIN_POLICIES = ("straight_line", "random", "tangent")
"""Baselines that need no model file (``tangent``: :class:`~marsnav.controllers.TangentPolicy`
for the row's configuration, the hand-written planner the learned policies are cloned from)."""
LEARNED_POLICIES = {"ppo_nofilter": "models/ppo_nofilter.npz", "ppo_cbf": "models/ppo_cbf.npz",
                    "ppo_cbf_f1": "models/ppo_cbf_f1.npz"}
"""The shipped learned policies and where they live (relative to the repository root)."""

FILTER_OFF = "off"
FILTER_TRAINING = "training"
"""The configuration the learned policy was trained with (its metadata's ``config``): its
filter, and for F1–F3 its execution rule."""
FILTER_ASSIGNMENT = "assignment"
"""``filter.mode: assignment``: guards the env's rule (boulder radius + clearance) exactly."""
FILTER_DEPLOYMENT = "deployment"
"""``filter.mode: deployment``: guards the footprint plus the execution and pose error margin."""


@dataclass(frozen=True)
class PolicySpec:
    """A policy by name: a built-in baseline (``path`` None) or an exported ``.npz``.

    ``sha256`` is the policy's digest (weights and metadata), recorded so that a resumed campaign
    refuses to mix results of two different models under one name.
    """

    name: str
    path: str | None = None
    sha256: str | None = None
    trained_config: dict[str, Any] | None = None
    """The :class:`~marsnav.system.SystemConfig` (as a dict) the policy was trained with (None
    for the built-in baselines)."""
    observation: tuple[str, ...] = ASSIGNMENT_OBSERVATION
    """The observation layout the policy reads."""
    trained_fidelity: str | None = None
    """The plant the policy was trained on (its metadata's ``training.settings.fidelity``)."""

    def __post_init__(self) -> None:
        check_policy_name(self.name)

    @property
    def needs_heading(self) -> bool:
        """Whether the policy reads the rover's heading, which the holonomic F0 plant lacks."""
        return reads_heading(self.observation)

    @property
    def learned(self) -> bool:
        return self.path is not None

    @property
    def trained_with_filter(self) -> bool:
        return self.trained_config is not None and self.trained_config["filter"]["mode"] != "none"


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
    """The filter a row "with the filter" uses (documented in docs/ARCHITECTURE.md):

    * a learned policy trained with a filter keeps its training configuration, at every
      fidelity (the execution rule, ``rover``, is the campaign's when it was trained at F0,
      which executes nothing);
    * otherwise (baselines, the policy trained without a filter): at F0 the assignment's filter,
      which is exact there because F0 moves exactly by ``w*``; at F1/F2 the deployment filter,
      whose margin covers the footprint of the rover that really turns and drives.
    """
    if policy.trained_with_filter:
        return FILTER_TRAINING
    return FILTER_ASSIGNMENT if fidelity == "F0" else FILTER_DEPLOYMENT


def row_config(row: Row, base: SystemConfig) -> SystemConfig:
    """The system configuration one row runs with: the policy's own for ``training``, else the
    campaign's with the row's filter mode. The rules are always the campaign's (its scenarios
    were drawn with them); a policy trained under other rules is refused.

    A ``training`` row never runs with less than the campaign asks of a row with the filter (a
    policy's metadata is sealed, not signed: :mod:`marsnav.system.safety_settings`): the filter a
    baseline gets at that fidelity (``assignment`` at F0, ``deployment`` beyond) with the
    campaign's margins and limits, each safety setting the more conservative of that and the
    policy's; the other settings stay the policy's. The shipped policies were trained with the
    defaults, so their rows are exactly their training configuration."""
    if row.filter_kind == FILTER_TRAINING:
        if not row.policy.trained_with_filter:
            raise ValueError(f"policy {row.policy.name!r} was trained without a filter; it has no "
                             "training filter to use")
        trained = SystemConfig.from_dict(row.policy.trained_config, f"policy {row.policy.name} metadata")
        if trained.env != base.env:
            raise ValueError(f"policy {row.policy.name!r} was trained under other env rules than the "
                             "campaign's; run the campaign with its configuration (--config)")
        if row.policy.trained_fidelity == "F0":
            # The F0 plant moves by w* itself: the policy learned nothing of how a rover executes
            # it, so the campaign's execution rule applies (and the margin the filter derives
            # from it).
            trained = trained.replace(rover=base.rover)
        floor = base.replace(**{"filter.mode": FILTER_ASSIGNMENT if row.fidelity == "F0" else FILTER_DEPLOYMENT})
        return conservative_config(floor, trained, source=f"policy {row.policy.name}")
    mode = {FILTER_OFF: "none", FILTER_ASSIGNMENT: "assignment", FILTER_DEPLOYMENT: "deployment"}
    if row.filter_kind not in mode:
        raise ValueError(f"unknown filter kind {row.filter_kind!r}")
    return base.replace(**{"filter.mode": mode[row.filter_kind]})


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
    config: SystemConfig = field(default_factory=SystemConfig)
    """The campaign's rules (``config.env``) and, for rows that do not use a policy's own, the
    rover and filter settings."""
    oracle_radius_m: float | None = None
    """Guarded radius of the oracle's disks; None means the env's ``boulder_radius + clearance``
    (the assignment's safety rule, the same yardstick for every row)."""
    shard_sizes: dict[str, int] = field(default_factory=lambda: dict(DEFAULT_SHARD_SIZES))
    block_size: int = SCENARIO_BLOCK

    def __post_init__(self) -> None:
        if not isinstance(self.episodes, int) or isinstance(self.episodes, bool) or self.episodes < 1:
            raise ValueError(f"episodes must be a positive integer, got {quote(self.episodes)}")
        if self.episodes > MAX_EPISODES:
            raise ValueError(f"episodes must be at most {MAX_EPISODES:,} (the summary holds each row's "
                             f"per-episode arrays in memory), got {quote(self.episodes)}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {quote(self.seed)}")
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
                                 f"scenario block ({self.block_size}), got {quote(size)}")
        count = len(self.shards())
        if count > MAX_SHARDS:
            raise ValueError(f"the campaign would have {count:,} shards, more than {MAX_SHARDS:,} (one "
                             "file each); raise the shard size or lower the episodes")

    @property
    def oracle_radius(self) -> float:
        return self.config.env.guarded_radius_m if self.oracle_radius_m is None else self.oracle_radius_m

    def shards(self, filter_radii: tuple[float, ...] = ()) -> ShardPlan:
        """Every task of the campaign, planned lazily (a :class:`ShardPlan`: nothing is built
        until asked for): oracle blocks first (the main radius, then each filter radius in
        ``filter_radii`` that differs from it), then each row's shards in order."""
        runs = [ShardRun(None, self.block_size, self.episodes)]
        runs += [ShardRun(None, self.block_size, self.episodes, radius)
                 for radius in sorted(set(filter_radii) - {self.oracle_radius})]
        runs += [ShardRun(row, self.shard_sizes[row.fidelity], self.episodes) for row in self.rows]
        return ShardPlan(tuple(runs))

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
            "config": self.config.to_dict(),
            "rows": [{"key": r.key, "fidelity": r.fidelity, "filter": r.filter_kind,
                      "policy": {**asdict(r.policy), "observation": list(r.policy.observation)}}
                     for r in self.rows],
        }


class ShardRun(Sequence[Shard]):
    """The shards of one row (or of the oracle at one radius): ``[lo, lo + size)`` for ``lo`` in
    ``range(0, episodes, size)``, each built when asked for (a range, not a list)."""

    def __init__(self, row: Row | None, size: int, episodes: int, oracle_radius_m: float | None = None) -> None:
        self.row, self.size, self.episodes, self.oracle_radius_m = row, size, episodes, oracle_radius_m
        self._starts = range(0, episodes, size)

    def __len__(self) -> int:
        return len(self._starts)

    @overload
    def __getitem__(self, index: int) -> Shard: ...

    @overload
    def __getitem__(self, index: slice) -> list[Shard]: ...

    def __getitem__(self, index: int | slice) -> Shard | list[Shard]:
        if isinstance(index, slice):
            return [self._shard(lo) for lo in self._starts[index]]
        return self._shard(self._starts[index])

    def __iter__(self) -> Iterator[Shard]:
        return (self._shard(lo) for lo in self._starts)

    def _shard(self, lo: int) -> Shard:
        return Shard(self.row, lo, min(lo + self.size, self.episodes), self.oracle_radius_m)


class ShardPlan(Sequence[Shard]):
    """Every shard of a campaign, lazily: a sequence of :class:`ShardRun` (its length is
    arithmetic, its shards are built as they are iterated), so a campaign's plan costs nothing
    whatever its size; :meth:`of_row` and :meth:`oracle` pick one run without a scan."""

    def __init__(self, runs: tuple[ShardRun, ...]) -> None:
        self.runs = runs

    def __len__(self) -> int:
        return sum(len(run) for run in self.runs)

    @overload
    def __getitem__(self, index: int) -> Shard: ...

    @overload
    def __getitem__(self, index: slice) -> list[Shard]: ...

    def __getitem__(self, index: int | slice) -> Shard | list[Shard]:
        if isinstance(index, slice):
            return [self[i] for i in range(len(self))[index]]
        if index < 0:
            index += len(self)
        for run in self.runs:
            if 0 <= index < len(run):
                return run[index]
            index -= len(run)
        raise IndexError("shard index out of range")

    def __iter__(self) -> Iterator[Shard]:
        for run in self.runs:
            yield from run

    def of_row(self, row: Row) -> ShardRun:
        """The shards of ``row``."""
        for run in self.runs:
            if run.row == row:
                return run
        raise KeyError(f"row {row.key} is not in the campaign")

    def oracle(self, radius_m: float | None = None) -> ShardRun:
        """The oracle's shards at the main radius (None) or at a filter's ``radius_m``."""
        for run in self.runs:
            if run.row is None and run.oracle_radius_m == radius_m:
                return run
        raise KeyError(f"the campaign has no oracle at radius {radius_m}")
