"""The deliverable plots of a deployment, drawn from the TXT rover log (assignment §7).

* ``trajectory.png``: the rover's (x, y) path on the map, the boulders, their guarded disks and
  the target square;
* ``orientation.png``: the rover's yaw over time against the direction the policy asked for;
* ``obstacle_distance.png``: distance from the reference point to the closest boulder edge over
  time, with the clearance line (below it is a hit).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from marsnav.env.config import EnvConfig
from marsnav.env.scenario import Scenario
from marsnav.telemetry.log import as_arrays, read_log

PLOT_FILES = ("trajectory.png", "orientation.png", "obstacle_distance.png")


def _pyplot():
    # Headless by default: these plots are made by tests, CI and the deploy command.
    import matplotlib

    if not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_all(log_path: str | os.PathLike[str], scenario: Scenario | None, out_dir: str | os.PathLike[str],
             rules: EnvConfig, guarded_radius_m: float | None = None) -> dict[str, Path]:
    """Draw the three plots from ``log_path`` into ``out_dir``; returns name -> path.

    ``scenario`` supplies boulders and target (``None``: trajectory without the map objects);
    ``rules`` the map, the boulder radius and the clearance rule. ``guarded_radius_m`` is the
    radius the deployed safety filter keeps the reference point out of, drawn when it differs
    from the rule's (the footprint-aware filter).
    """
    boulder_radius_m, clearance_m = rules.boulder_radius_m, rules.clearance_m
    target_half_size_m, map_size_m = rules.target_half_size_m, rules.map_size_m
    records = read_log(log_path)
    if not records:
        raise ValueError(f"rover log {log_path} has no data rows to plot")
    data = as_arrays(records)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    paths = {
        "trajectory": _trajectory(plt, data, scenario, out / PLOT_FILES[0], boulder_radius_m,
                                  clearance_m, guarded_radius_m, target_half_size_m, map_size_m),
        "orientation": _orientation(plt, data, out / PLOT_FILES[1]),
        "obstacle_distance": _obstacle_distance(plt, data, out / PLOT_FILES[2], clearance_m,
                                                guarded_radius_m, boulder_radius_m),
    }
    return paths


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _trajectory(plt, data, scenario, path: Path, boulder_r: float, clearance: float,
                guarded: float | None, target_half: float, map_size: float) -> Path:
    Circle, Rectangle = plt.Circle, plt.Rectangle  # matplotlib.patches' (through pyplot: one guard)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    ax.add_patch(Rectangle((0, 0), map_size, map_size, fill=False, color="0.3", lw=1))
    if scenario is not None:
        for i, (bx, by) in enumerate(scenario.boulders):
            ax.add_patch(Circle((bx, by), boulder_r, color="saddlebrown", alpha=0.85,
                                label="boulder" if i == 0 else None))
            ax.add_patch(Circle((bx, by), boulder_r + clearance, fill=False, color="tab:red", ls="--",
                                label=f"clearance ({boulder_r + clearance:g} m)" if i == 0 else None))
            if guarded is not None and not np.isclose(guarded, boulder_r + clearance):
                ax.add_patch(Circle((bx, by), guarded, fill=False, color="tab:orange", ls=":",
                                    label=f"filter guard ({guarded:.2f} m)" if i == 0 else None))
        tx, ty = scenario.target
        ax.add_patch(Rectangle((tx - target_half, ty - target_half), 2 * target_half, 2 * target_half,
                               color="tab:green", alpha=0.5, label="target"))
        ax.plot(*scenario.rover, "ks", ms=6, label="start")
    ax.plot(data["x_m"], data["y_m"], "-", color="tab:blue", lw=1.5, label="rover path")
    ax.plot(data["x_m"], data["y_m"], ".", color="tab:blue", ms=3)
    ax.set_xlim(-0.5, map_size + 0.5)
    ax.set_ylim(-0.5, map_size + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Rover trajectory")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return _save(plt, fig, path)


def _orientation(plt, data, path: Path) -> Path:
    t = data["time_s"]
    # Unwrap the yaw so a heading passing ±180° draws as a continuous line; the other directions
    # are drawn next to it (_direction_deg). Stale cycles made no decision (NaN policy output):
    # drawn as marks, left out of the curves.
    yaw = np.degrees(np.unwrap(data["yaw_rad"]))
    decided = np.isfinite(data["policy_dx"]) & np.isfinite(data["policy_dy"])
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(t, yaw, "-", label="rover yaw", color="tab:blue")
    if np.any(decided):
        ax.plot(t[decided], _direction_deg(data["policy_dx"], data["policy_dy"], decided, yaw), "--",
                label="policy direction", color="tab:orange")
    filtered = decided & (np.hypot(data["filtered_vx_m_s"], data["filtered_vy_m_s"]) > 0)
    if np.any(filtered):
        ax.plot(t[filtered], _direction_deg(data["filtered_vx_m_s"], data["filtered_vy_m_s"], filtered, yaw),
                ":", label="filtered velocity direction", color="tab:green")
    _mark_stale(ax, data, yaw)
    return _finish_time_plot(plt, fig, ax, "angle [deg]", "Rover orientation vs policy output direction", path)


def _direction_deg(dx: np.ndarray, dy: np.ndarray, where: np.ndarray, yaw_deg: np.ndarray) -> np.ndarray:
    """The direction of ``(dx, dy)`` at the samples ``where`` (a non-empty mask), in degrees,
    unwrapped and shifted by whole turns to start next to the unwrapped yaw: the same angle,
    drawn where it is comparable."""
    direction = np.degrees(np.unwrap(np.arctan2(dy[where], dx[where])))
    return direction + 360.0 * np.round((yaw_deg[where][0] - direction[0]) / 360.0)


def _finish_time_plot(plt, fig, ax, ylabel: str, title: str, path: Path) -> Path:
    """Labels, grid and legend of a plot over time; saved to ``path``."""
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def _mark_stale(ax, data, values) -> None:  # noqa: ANN001 - a matplotlib Axes
    """Red crosses at the stale cycles (no fresh input: no decision, the rover stopped)."""
    stale = data["stale"] > 0
    if np.any(stale):
        ax.plot(data["time_s"][stale], np.asarray(values)[stale], "x", color="tab:red", ms=5,
                label="stale cycle (no fresh input)")


def _obstacle_distance(plt, data, path: Path, clearance: float, guarded: float | None,
                       boulder_r: float) -> Path:
    t = data["time_s"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(t, data["obstacle_distance_m"], "-", color="tab:blue", label="distance to closest boulder edge")
    _mark_stale(ax, data, data["obstacle_distance_m"])
    ax.axhline(clearance, color="tab:red", ls="--", label=f"clearance {clearance:g} m")
    if guarded is not None and not np.isclose(guarded - boulder_r, clearance):
        ax.axhline(guarded - boulder_r, color="tab:orange", ls=":",
                   label=f"filter guard {guarded - boulder_r:.2f} m")
    ax.set_ylim(bottom=0)
    return _finish_time_plot(plt, fig, ax, "distance [m]", "Distance to the closest obstacle", path)
