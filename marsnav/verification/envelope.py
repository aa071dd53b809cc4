"""The safety envelope: one disturbance swept over magnitudes, a campaign per magnitude.

``marsnav stress`` runs one ordinary campaign per magnitude ``V`` of one disturbance setting
``KEY`` (:class:`marsnav.system.sections.DisturbanceConfig`), each in ``OUT/KEY=V/`` with the
campaign's configuration but ``disturbance.KEY = V``; this module plans those points
(:func:`plan_points`), runs them through a campaign runner it is given (:func:`sweep`), and
gathers what each row does as the magnitude grows into one :class:`Envelope`: the probability of
a footprint breach and of an assignment collision with their Clopper–Pearson 95 % upper bounds,
the success rate with its Wilson 95 % interval, the mean time over the F1 reference, the pose
error the row's filter certifies, and the first magnitude at which the footprint was breached.

Writers: ``envelope.json`` (:meth:`Envelope.to_dict`), ``envelope.md``
(:func:`markdown_table`), ``envelope.png`` (:func:`plot_envelope`, matplotlib, Agg).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shlex
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import marsnav
from marsnav.system.config import SystemConfig
from marsnav.system.sections import DisturbanceConfig
from marsnav.verification.spec import CampaignSpec, row_config
from marsnav.verification.summary import RowSummary

ENVELOPE_JSON = "envelope.json"
ENVELOPE_MD = "envelope.md"
ENVELOPE_PNG = "envelope.png"
SECTION = "disturbance"
NOT_A_MAGNITUDE = ("seed",)
"""Settings of the disturbance section that are no magnitude (``seed`` seeds the draws)."""
POSE_BUDGET = "filter.pose_error_m"
POSE_KEYS = ("pose_noise_m", "pose_bias_m")
"""The disturbances the configuration certifies a budget for: the measured position is at most
``pose_noise_m + pose_bias_m`` from the true one, and the deployment filter's margin covers a
pose error up to ``filter.pose_error_m`` (:class:`marsnav.system.derived.DeploymentMargin`).
No other disturbance but :data:`DROPOUT_KEY` has a budget: the margin does not account for them."""
DROPOUT_KEY = "pose_dropout"
"""Certified at every rate under a filter: the decision holds the rover on a dropped pose
(:mod:`marsnav.loop.stale_pose`), so a dropout adds no pose error; it costs time, not safety."""


def disturbance_keys() -> tuple[str, ...]:
    """The disturbance settings a sweep may vary (every field of :class:`DisturbanceConfig` but
    :data:`NOT_A_MAGNITUDE`), in the section's order."""
    return tuple(f.name for f in dataclasses.fields(DisturbanceConfig) if f.name not in NOT_A_MAGNITUDE)


def value_text(value: float) -> str:
    """``value`` as the folder name writes it: the shortest text that reads back as the same
    float (``0``, ``0.05``, ``1e-05``), so two magnitudes never share a folder."""
    text = repr(float(value) + 0.0)  # + 0.0: -0.0 is 0
    return text[:-2] if text.endswith(".0") else text


def point_dir_name(key: str, value: float) -> str:
    """The campaign folder of one magnitude inside the sweep's folder: ``KEY=V``."""
    return f"{key}={value_text(value)}"


def point_config(base: SystemConfig, key: str, value: float) -> SystemConfig:
    """``base`` with ``disturbance.KEY = value``; :class:`~marsnav.env.config.ConfigError`
    naming the key when the value is outside its range or does not fit the rest."""
    return base.replace(**{f"{SECTION}.{key}": float(value) + 0.0})


def certified_budget(key: str, config: SystemConfig) -> float | None:
    """The magnitude of disturbance ``key`` that a row running with ``config`` is certified to
    tolerate, in the key's unit; None when the configuration certifies no budget for it.

    Only the pose errors have one (:data:`POSE_KEYS`): the deployment filter's margin covers a
    pose error up to ``filter.pose_error_m`` (m), shared by noise and bias, so the swept key's
    share is that minus the other one's fixed value (negative: the fixed one alone exceeds it);
    the assignment filter guards the rule at the measured pose, with no margin (0 m); without a
    filter nothing is certified (None). A pose dropout is certified at every rate (1) under a
    filter (:data:`DROPOUT_KEY`)."""
    if key not in (*POSE_KEYS, DROPOUT_KEY) or config.derived.guarded_radius_m is None:
        return None
    if key == DROPOUT_KEY:
        return 1.0
    margin = config.derived.margin
    other = sum(getattr(config.disturbance, k) for k in POSE_KEYS if k != key)
    allowed = 0.0 if margin is None else margin.pose_error_m
    return allowed - other


def budget_note(key: str) -> str:
    """What the envelope's ``budget`` means for ``key``, in words."""
    if key in POSE_KEYS:
        others = [k for k in POSE_KEYS if k != key]
        return (f"{POSE_BUDGET} of the row's configuration (the pose error the deployment filter's "
                f"margin covers), less the fixed {SECTION}.{others[0]}; 0 for the assignment filter "
                "(no margin); null without a filter")
    if key == DROPOUT_KEY:
        return ("1 (every rate) under a filter: the decision holds the rover on a dropped pose (the "
                "previous measurement again after a motion, marsnav.loop.stale_pose), so a dropout "
                "adds no pose error, only time; null without a filter")
    return (f"null: the configuration certifies no budget for {SECTION}.{key} (the filter's margin "
            "does not account for it)")


@dataclass(frozen=True)
class EnvelopePoint:
    """One row at one magnitude: its campaign's figures (fractions; bounds at 95 %)."""

    value: float
    episodes: int
    footprint_breaches: int
    """Episodes in which the rover's body touched a boulder (:attr:`RowSummary.footprint_breaches`:
    the plan-view footprint overlapped a boulder disk at F0 and F1, a physical contact at F2)."""
    footprint_breach_rate: float
    footprint_breach_cp95_upper: float
    collisions: int
    """Episodes that broke the assignment's clearance rule (outcome ``collision``)."""
    collision_rate: float
    collision_cp95_upper: float
    success_rate: float
    success_wilson95: tuple[float, float]
    time_over_f1_reference_mean: float | None
    """Mean over the successful episodes of time / F1 reference time (F1, F2 rows; None at F0
    or when no episode succeeded)."""

    @classmethod
    def of(cls, value: float, row: RowSummary) -> EnvelopePoint:
        """The point of ``row`` (a campaign row's summary) at magnitude ``value``; ``ValueError``
        for a summary written before the footprint metric existed."""
        if row.footprint_breaches is None or row.footprint_breach_cp95_upper is None:
            raise ValueError(f"row {row.key}'s summary has no footprint breaches (written by an older "
                             "marsnav); run its campaign again with --resume to summarise it anew")
        reference = row.time_over_f1_reference
        return cls(value=float(value), episodes=row.episodes,
                   footprint_breaches=int(row.footprint_breaches),
                   footprint_breach_rate=row.footprint_breaches / row.episodes,
                   footprint_breach_cp95_upper=float(row.footprint_breach_cp95_upper),
                   collisions=int(row.counts["collision"]), collision_rate=float(row.collision_rate),
                   collision_cp95_upper=float(row.collision_cp95_upper),
                   success_rate=float(row.success_rate),
                   success_wilson95=(float(row.success_wilson95[0]), float(row.success_wilson95[1])),
                   time_over_f1_reference_mean=None if reference is None else reference["mean"])


def first_breach(points: Sequence[EnvelopePoint]) -> float | None:
    """The smallest magnitude at which an episode breached the footprint (None: none did)."""
    breached = [p.value for p in points if p.footprint_breaches > 0]
    return min(breached) if breached else None


@dataclass(frozen=True)
class EnvelopeRow:
    """One campaign row (policy, filter, fidelity) across the magnitudes, in increasing order."""

    key: str
    label: str
    policy: str
    fidelity: str
    filter: str
    budget: float | None
    """:func:`certified_budget` of the row's configuration, in the key's unit (None: none for
    this key)."""
    points: tuple[EnvelopePoint, ...]

    @property
    def first_breach(self) -> float | None:
        """:func:`first_breach` of the row's points."""
        return first_breach(self.points)


@dataclass(frozen=True)
class Envelope:
    """A disturbance sweep's result (``envelope.json``): for each campaign row and each
    magnitude of ``disturbance.KEY``, the safety and performance figures of that point's
    campaign (``OUT/KEY=V/summary.json``)."""

    disturbance: str
    """The swept setting, ``KEY`` of ``disturbance.KEY``."""
    values: tuple[float, ...]
    """The magnitudes, increasing (the key's unit, e.g. m for ``pose_bias_m``)."""
    campaigns: tuple[str, ...]
    """Each magnitude's campaign folder, relative to the sweep's folder."""
    budget_setting: str | None
    """The setting that certifies a budget for the key (``filter.pose_error_m``), or None."""
    budget_note: str
    rows: tuple[EnvelopeRow, ...]
    seed: int
    """The campaigns' seed (every point runs the same scenarios)."""
    episodes: int
    """Scenarios per row and point."""
    command: tuple[str, ...]
    """The command line that ran the sweep."""
    marsnav_version: str = marsnav.__version__

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: every field, each row with its ``first_breach`` (null: none)."""
        data = dataclasses.asdict(self)
        data["command_line"] = shlex.join(self.command)
        for entry, row in zip(data["rows"], self.rows):
            entry["first_breach"] = row.first_breach
        return _lists(data)


def _lists(value: Any) -> Any:
    """``value`` with every tuple a list (as JSON reads it back)."""
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lists(v) for v in value]
    return value


@dataclass(frozen=True)
class Point:
    """One magnitude of a sweep: its value, the campaign it runs, and that campaign's folder."""

    value: float
    spec: CampaignSpec
    out_dir: Path


def sorted_values(values: Sequence[float]) -> tuple[float, ...]:
    """``values`` increasing (``-0.0`` as 0); ``ValueError`` naming a value given twice or one
    that is not a finite number."""
    seen: dict[float, float] = {}
    for value in values:
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
            raise ValueError(f"{value!r} is not a finite number")
        number = float(value) + 0.0
        if number in seen:
            raise ValueError(f"{value_text(number)} is given twice; give each magnitude once")
        seen[number] = number
    return tuple(sorted(seen))


def plan_points(spec: CampaignSpec, key: str, values: Sequence[float], out_dir: Path) -> tuple[Point, ...]:
    """The sweep's points: for each magnitude (increasing), ``spec`` with ``disturbance.KEY`` set
    to it, in ``out_dir/KEY=V``. Raises ``ValueError`` for an unknown key or repeated value and
    :class:`~marsnav.env.config.ConfigError` naming the key for a value it refuses."""
    if key not in disturbance_keys():
        raise ValueError(f"{key!r} is not a disturbance setting; use one of {', '.join(disturbance_keys())}")
    return tuple(Point(v, dataclasses.replace(spec, config=point_config(spec.config, key, v)),
                       out_dir / point_dir_name(key, v)) for v in sorted_values(values))


def build_envelope(key: str, points: Sequence[Point], summaries: Sequence[Mapping[str, Any]],
                   command: Sequence[str]) -> Envelope:
    """The :class:`Envelope` of a sweep from each point's campaign summary (the dictionary
    ``summary.json`` holds), in the order of ``points``."""
    if not points or len(points) != len(summaries):
        raise ValueError(f"need one summary per point, got {len(summaries)} for {len(points)} points")
    spec = points[0].spec
    per_point = [{r["key"]: RowSummary.from_dict(r) for r in s["rows"]} for s in summaries]
    rows = []
    for row in spec.rows:
        first = per_point[0][row.key]
        rows.append(EnvelopeRow(
            key=row.key, label=first.label, policy=first.policy, fidelity=first.fidelity,
            filter=first.filter, budget=certified_budget(key, row_config(row, spec.config)),
            points=tuple(EnvelopePoint.of(p.value, summary[row.key]) for p, summary in zip(points, per_point))))
    return Envelope(disturbance=key, values=tuple(p.value for p in points),
                    campaigns=tuple(p.out_dir.name for p in points),
                    budget_setting=POSE_BUDGET if key in POSE_KEYS else None, budget_note=budget_note(key),
                    rows=tuple(rows), seed=spec.seed, episodes=spec.episodes, command=tuple(command))


def sweep(key: str, points: Sequence[Point], run: Callable[[Point], Mapping[str, Any]],
          command: Sequence[str]) -> Envelope:
    """Run each point's campaign with ``run`` (it returns the campaign's summary dictionary), in
    order of increasing magnitude, and gather the :class:`Envelope`. An interruption inside
    ``run`` leaves the finished points' campaigns in their folders, to be resumed."""
    return build_envelope(key, points, [run(point) for point in points], command)


# -- writers -----------------------------------------------------------------------------------
def write_json(envelope: Envelope, path: Path) -> None:
    """``envelope.json``, written through a temporary file (never half a file)."""
    _write_atomic(path, json.dumps(envelope.to_dict(), indent=2) + "\n")


def write_markdown(envelope: Envelope, path: Path) -> None:
    """``envelope.md``: :func:`markdown_table`, written through a temporary file."""
    _write_atomic(path, markdown_table(envelope) + "\n")


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _pct(value: float) -> str:
    return f"{100.0 * value:.2f}"


def budget_text(key: str, budget: float | None) -> str:
    """A row's certified ``budget`` for ``key`` in words: ``0.05 m``, ``every rate``, ``none``."""
    if budget is None:
        return "none"
    return "every rate" if key == DROPOUT_KEY else f"{budget:g} m"


def _within(value: float, budget: float | None) -> str:
    return "–" if budget is None else ("yes" if value <= budget + 1e-12 else "**no**")


def markdown_table(envelope: Envelope) -> str:
    """The envelope as Markdown: one line per row and magnitude (footprint breaches and
    collisions with their CP 95 % upper bounds, success with its Wilson 95 % interval, mean
    time over the F1 reference, whether the magnitude is within the row's certified budget),
    then per row its budget and first breach."""
    key = envelope.disturbance
    lines = [f"# Envelope of {SECTION}.{key}", "",
             f"Command: `{shlex.join(envelope.command)}`  ",
             f"Seed {envelope.seed}, {envelope.episodes:,} scenarios per row and magnitude; each "
             f"magnitude's campaign is in `{key}=V/`; marsnav {envelope.marsnav_version}.", "",
             f"| row | {key} | episodes | footprint breaches | P(breach) ≤ (CP 95%) | collisions | "
             "P(collision) ≤ (CP 95%) | success % (Wilson 95%) | time / F1 reference mean | within budget |",
             "|" + "|".join(["---"] * 10) + "|"]
    for row in envelope.rows:
        for p in row.points:
            low, high = p.success_wilson95
            time = "–" if p.time_over_f1_reference_mean is None else f"{p.time_over_f1_reference_mean:.3f}"
            lines.append(f"| {row.fidelity} {row.label} | {value_text(p.value)} | {p.episodes:,} | "
                         f"{p.footprint_breaches:,} | {p.footprint_breach_cp95_upper:.2e} | {p.collisions:,} | "
                         f"{p.collision_cp95_upper:.2e} | {_pct(p.success_rate)} ({_pct(low)}–{_pct(high)}) | "
                         f"{time} | {_within(p.value, row.budget)} |")
    lines += ["", f"| row | certified budget ({envelope.budget_setting or 'none'}) | first breach |",
              "|---|---|---|"]
    for row in envelope.rows:
        breach = "none" if row.first_breach is None else value_text(row.first_breach)
        lines.append(f"| {row.fidelity} {row.label} | {budget_text(envelope.disturbance, row.budget)} | {breach} |")
    lines += ["", f"Certified budget: {envelope.budget_note}."]
    return "\n".join(lines)


def _pyplot():  # noqa: ANN202 - matplotlib's module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bound_panel(ax: Any, row: EnvelopeRow, count: str, upper: str, colour: str) -> None:
    """P(event) with its CP 95 % upper bound against the magnitude on a log axis: a point with
    an error bar up to the bound where events occurred, the bound alone (a down triangle) where
    none did (0 cannot be drawn on a log axis; the bound is what the campaign shows)."""
    values = [p.value for p in row.points]
    rates = [getattr(p, count) / p.episodes for p in row.points]
    bounds = [getattr(p, upper) for p in row.points]
    ax.plot(values, bounds, ":", color=colour, lw=0.8)
    hit = [i for i, r in enumerate(rates) if r > 0]
    if hit:
        ax.errorbar([values[i] for i in hit], [rates[i] for i in hit],
                    yerr=[[0.0] * len(hit), [bounds[i] - rates[i] for i in hit]],
                    fmt="o", color=colour, capsize=3, label=f"{row.fidelity} {row.policy} ({row.filter})")
    zero = [i for i, r in enumerate(rates) if r == 0]
    if zero:
        ax.plot([values[i] for i in zero], [bounds[i] for i in zero], "v", color=colour, mfc="none",
                label=f"{row.fidelity} {row.policy} ({row.filter}): 0 events, CP 95% bound")


def plot_envelope(envelope: Envelope, path: Path) -> None:
    """``envelope.png``: P(footprint breach) and P(assignment collision) with CP 95 % bounds
    (log y), the success rate with its Wilson 95 % interval and the mean time over the F1
    reference, each against the magnitude; a dashed vertical line at each row's certified
    budget, a star at each row's first breach."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), sharex=True)
    (breach_ax, collision_ax), (success_ax, time_ax) = axes
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, row in enumerate(envelope.rows):
        colour = colours[i % len(colours)]
        name = f"{row.fidelity} {row.policy} ({row.filter})"
        _bound_panel(breach_ax, row, "footprint_breaches", "footprint_breach_cp95_upper", colour)
        _bound_panel(collision_ax, row, "collisions", "collision_cp95_upper", colour)
        values = [p.value for p in row.points]
        success = [p.success_rate for p in row.points]
        success_ax.errorbar(values, success, yerr=[[s - p.success_wilson95[0] for s, p in zip(success, row.points)],
                                                   [p.success_wilson95[1] - s for s, p in zip(success, row.points)]],
                            fmt="o-", color=colour, capsize=3, label=name)
        timed = [(p.value, p.time_over_f1_reference_mean) for p in row.points
                 if p.time_over_f1_reference_mean is not None]
        if timed:
            time_ax.plot(*zip(*timed), "o-", color=colour, label=name)
        if row.first_breach is not None:
            at = next(p for p in row.points if p.value == row.first_breach)
            breach_ax.plot([at.value], [at.footprint_breaches / at.episodes], "*", color=colour, ms=15, mfc="none",
                           label=f"{name}: first breach at {value_text(at.value)}")
        if row.budget is not None:
            for ax in axes.ravel():
                ax.axvline(row.budget, color=colour, ls="--", lw=1,
                           label=f"{name}: certified budget {row.budget:g}" if ax is breach_ax else None)
    for ax, title in ((breach_ax, "P(footprint breach)"), (collision_ax, "P(assignment collision)")):
        ax.set_yscale("log")
        ax.set_title(f"{title}, CP 95% upper bound")
        ax.set_ylabel("probability per episode")
    success_ax.set_title("success rate, Wilson 95%")
    success_ax.set_ylim(-0.02, 1.02)
    time_ax.set_title("mean time / F1 reference (successful episodes)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel(f"{SECTION}.{envelope.disturbance}")
    fig.suptitle(f"Envelope of {SECTION}.{envelope.disturbance}: seed {envelope.seed}, "
                 f"{envelope.episodes:,} scenarios per row and magnitude")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_envelope(envelope: Envelope, out_dir: Path, plots: bool = True) -> list[Path]:
    """Write ``envelope.json``, ``envelope.md`` and (with ``plots``) ``envelope.png`` into
    ``out_dir``; returns the files."""
    paths = [out_dir / ENVELOPE_JSON, out_dir / ENVELOPE_MD]
    write_json(envelope, paths[0])
    write_markdown(envelope, paths[1])
    if plots:
        paths.append(out_dir / ENVELOPE_PNG)
        plot_envelope(envelope, paths[-1])
    return paths
