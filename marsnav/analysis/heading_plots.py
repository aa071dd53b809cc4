"""Figures of the heading-loop analysis (:mod:`marsnav.analysis.heading_analysis`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: the analysis runs on headless machines
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from marsnav.analysis.heading_analysis import StepResponse  # noqa: E402


def plot_step_responses(responses: list[StepResponse], max_rate_deg_s: float, tolerance_deg: float,
                        path: Path) -> Path:
    """Heading and commanded rate per cycle, saturated loop vs the linear (deadbeat) model."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, constrained_layout=True)
    for r, colour in zip(responses, plt.cm.viridis(np.linspace(0.0, 0.85, len(responses)))):
        label = f"{math.degrees(r.turn_rad):g}° turn"
        top.step(r.cycles, np.degrees(r.heading_rad), where="post", color=colour, lw=2,
                 label=f"{label}: aligned after {r.cycles_to_align} "
                       f"cycle{'' if r.cycles_to_align == 1 else 's'}")
        top.step(r.cycles, np.degrees(r.linear_heading_rad), where="post", color=colour, lw=1, ls="--")
        bottom.step(r.cycles, np.degrees(r.rate_rad_s), where="post", color=colour, lw=2, label=label)
    top.plot([], [], "k--", lw=1, label="linear model (no saturation): 1 cycle")
    top.set_ylabel("heading ψ (deg)")
    top.set_title("Heading loop step responses (saturated P law on a discrete integrator)")
    top.legend(fontsize=8, loc="lower right")
    top.grid(alpha=0.3)
    bottom.axhline(max_rate_deg_s, color="red", ls=":", label=f"rate limit {max_rate_deg_s:g}°/s")
    bottom.set_ylabel("commanded ω (deg/s)")
    bottom.set_xlabel(f"cycle k (Δt = 1 s); drives once |e| < {tolerance_deg:g}°")
    bottom.legend(fontsize=8, loc="upper right")
    bottom.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_cycles_to_align(table: dict[str, Any], path: Path) -> Path:
    """Cycles to align against the turn angle: simulation, exact count and the ceil rule."""
    angle = np.asarray(table["angle_deg"])
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    ax.step(angle, table["ceil_rule"], where="mid", color="grey", lw=3, alpha=0.5,
            label="ceil(|θ| / 10°)")
    ax.plot(angle, table["formula"], color="C1", lw=1.5, label="exact count (cycles_to_align)")
    ax.plot(angle, table["simulated"], "o", ms=2.5, color="C0", label="simulated (python-control)")
    ax.set_xlabel("turn angle |θ| (deg)")
    ax.set_ylabel("turning cycles before driving")
    ax.set_title("Cycles to align: ceil(|θ|/10°), one fewer where 0 < |θ| mod 10° < 1°")
    ax.set_xlim(0, 180)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_pole_locus(dt_s: float, gain_per_s: float, path: Path) -> Path:
    """The closed-loop pole ``1 − KΔt`` as the gain varies, with the unit circle (stability)."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5), constrained_layout=True)
    circle = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(circle), np.sin(circle), "k:", lw=1, label="unit circle")
    k = np.linspace(0.0, 2.0 / dt_s, 50)
    ax.plot(1.0 - k * dt_s, np.zeros_like(k), color="C0", lw=3, alpha=0.6,
            label="pole 1 − KΔt, 0 < KΔt < 2 (stable)")
    ax.plot([1.0 - gain_per_s * dt_s], [0.0], "rx", ms=12, mew=3,
            label=f"K = {gain_per_s:g}/s: pole at z = {1.0 - gain_per_s * dt_s:g} (deadbeat)")
    ax.plot([1.0], [0.0], "ko", mfc="none", ms=9, label="open-loop pole z = 1 (integrator)")
    ax.set_aspect("equal")
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.3, 1.3)
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title("Heading loop: closed-loop pole vs gain")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
