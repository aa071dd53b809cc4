"""Campaign figures: outcomes per row, time relative to the oracle, clearances, worst episodes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from marsnav.env.rules import Event
from marsnav.verification.spec import Arrays, CampaignSpec, Row
from marsnav.verification.summary import OUTCOMES

_COLOURS = {"reached_target": "tab:green", "collision": "tab:red", "out_of_bounds": "tab:orange",
            "timeout": "tab:gray"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path, dpi: int = 120) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_outcomes(summary: dict[str, Any], path: Path) -> None:
    """Stacked bars: share of each outcome per row."""
    plt = _pyplot()
    rows = summary["rows"]
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(rows) + 1.5))
    labels = [f"{r['fidelity']} {r['label']}" for r in rows]
    left = np.zeros(len(rows))
    for outcome in OUTCOMES:
        share = np.array([r["counts"][outcome] / r["episodes"] for r in rows])
        ax.barh(labels, share, left=left, color=_COLOURS[outcome], label=outcome)
        left += share
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of episodes")
    ax.invert_yaxis()
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Outcomes per row")
    _save(plt, fig, path)


def _histogram_panels(rows: list[tuple[str, str, np.ndarray]], bins: np.ndarray, xlabel: str,
                      reference: dict[str, Any], path: Path) -> None:
    """One panel per fidelity (rows are ``(fidelity, label, values)``), each row's values as a
    step histogram over ``bins`` (values outside clipped to the end bins; an empty row draws
    nothing), a vertical ``reference`` line (``axvline`` keywords, ``x`` among them), log
    density; written to ``path``."""
    plt = _pyplot()
    fidelities = list(dict.fromkeys(f for f, _, _ in rows))
    fig, grid = plt.subplots(1, len(fidelities), figsize=(6.5 * len(fidelities), 4.5), squeeze=False)
    axes = dict(zip(fidelities, grid[0]))
    for fidelity, label, values in rows:
        if values.size:
            axes[fidelity].hist(np.clip(values, bins[0], bins[-1]), bins=bins, histtype="step",
                                density=True, label=label)
    for fidelity, ax in axes.items():
        ax.axvline(**reference)
        ax.set_yscale("log")
        ax.set_title(fidelity)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("density")
        ax.legend(fontsize=7)
    _save(plt, fig, path)


def plot_time_ratio(rows: list[tuple[str, str, np.ndarray]], path: Path) -> None:
    """Histogram of time / oracle time over the successful episodes, one panel per fidelity."""
    finite = [(fidelity, label, r[np.isfinite(r)]) for fidelity, label, r in rows]
    top = max([np.percentile(r, 99.5) for _, _, r in finite if r.size] + [1.1])
    bins = np.linspace(min([r.min() for _, _, r in finite if r.size] + [1.0]), top, 80)
    _histogram_panels(finite, bins, "time to target / oracle time (successful episodes)",
                      {"x": 1.0, "color": "k", "lw": 0.8}, path)


def plot_clearance(rows: list[tuple[str, str, np.ndarray]], clearance_rule_m: float, path: Path) -> None:
    """Histogram of each episode's smallest clearance to a boulder edge along the segments,
    one panel per fidelity."""
    allv = np.concatenate([v for _, _, v in rows])
    bins = np.linspace(max(float(np.min(allv)), -1.0), float(np.percentile(allv, 99.5)), 80)
    _histogram_panels(rows, bins, "min clearance to a boulder edge along the path (m)",
                      {"x": clearance_rule_m, "color": "tab:red", "lw": 1, "ls": "--",
                       "label": "required clearance"}, path)


def plot_worst(found: list[dict[str, Any]], spec: CampaignSpec, path: Path,
               filter_radii: dict[str, float] | None = None) -> None:
    """Grid of the worst episodes: boulders, the rule's guarded disks (boulder radius plus
    clearance, dashed), the filter's guarded disks where they differ (dotted), target, trajectory."""
    plt = _pyplot()
    Circle, Rectangle = plt.Circle, plt.Rectangle  # matplotlib.patches' (through pyplot: one guard)
    cols = min(4, len(found))
    rows = (len(found) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.8 * rows), squeeze=False)
    config = spec.config.env
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, item in zip(axes.ravel(), found):
        ax.set_axis_on()
        scenario, traj = item["scenario"], item["trajectory"]
        guarded = (filter_radii or {}).get(item["row"].key)
        for c in scenario.boulders:
            ax.add_patch(Circle(c, config.boulder_radius_m, color="saddlebrown", alpha=0.8))
            ax.add_patch(Circle(c, config.guarded_radius_m, fill=False, ls="--", color="saddlebrown"))
            if guarded is not None and abs(guarded - config.guarded_radius_m) > 1e-6:
                ax.add_patch(Circle(c, guarded, fill=False, ls=":", color="tab:purple"))
        h = config.target_half_size_m
        ax.add_patch(Rectangle(scenario.target - h, 2 * h, 2 * h, color="tab:green", alpha=0.4))
        ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:blue", lw=1)
        ax.plot(*scenario.rover, "o", color="tab:blue", ms=4)
        ax.set_xlim(0, config.map_size_m)
        ax.set_ylim(0, config.map_size_m)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        row = item["row"]
        ax.set_title(f"{row.key} #{item['index']}\n{item['event']}, {item['steps']} steps, "
                     f"clearance {item['clearance']:.2f} m", fontsize=7)
    fig.suptitle("Worst episodes (collisions, then footprint breaches, leaving the map, timeouts, smallest clearance)")
    _save(plt, fig, path, dpi=110)


def write_plots(spec: CampaignSpec, summary: dict[str, Any], rows: list[tuple[Row, Arrays]],
                worst: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """Write every campaign figure into ``out_dir``; returns the files.

    ``rows``: each row's per-episode arrays (with ``oracle_time_s``); ``worst``: the worst
    episodes' trajectories the campaign kept (no rollout is re-run here)."""
    ratios, clearances = [], []
    for (row, arrays), entry in zip(rows, summary["rows"]):
        success = arrays["event"] == int(Event.REACHED_TARGET)
        ratios.append((row.fidelity, entry["label"], (arrays["time_s"] / arrays["oracle_time_s"])[success]))
        clearances.append((row.fidelity, entry["label"], arrays["min_segment_clearance_m"]))
    paths = [out_dir / "outcomes.png", out_dir / "time_ratio.png", out_dir / "clearance.png"]
    plot_outcomes(summary, paths[0])
    plot_time_ratio(ratios, paths[1])
    plot_clearance(clearances, spec.config.env.clearance_m, paths[2])
    if worst:
        paths.append(out_dir / "worst_episodes.png")
        radii = {r["key"]: r["filter_config"]["guarded_radius_m"] for r in summary["rows"]
                 if r.get("filter_config")}
        plot_worst(worst, spec, paths[-1], radii)
    return paths
