"""Top-down picture of the map: boulders with their guarded radius, target, rover and trail."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

from marsnav.env.config import EnvConfig
from marsnav.env.scenario import Scenario

# A Mars palette that stays readable in print and for colour-blind readers (blue vs ochre).
SOIL = "#d9a46a"
SOIL_GRID = "#c98f55"
BOULDER = "#5b4636"
GUARD = "#b23a1e"
TARGET = "#2e8b57"
ROVER = "#1f5fbf"
TRAIL = "#123a75"


def _matplotlib(pyplot: bool) -> SimpleNamespace:
    """The pieces of matplotlib the renderer draws with (``pyplot`` only for a window): the one
    import of matplotlib, an optional dependency (extras ``train``, ``verify``)."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_rgba
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Rectangle

    plt = None
    if pyplot:
        import matplotlib.pyplot as plt
    return SimpleNamespace(matplotlib=matplotlib, FigureCanvasAgg=FigureCanvasAgg, to_rgba=to_rgba,
                           Figure=Figure, Line2D=Line2D, Circle=Circle, Patch=Patch, Rectangle=Rectangle,
                           plt=plt)


class MapRenderer:
    """Draws a scenario and a trajectory with matplotlib's Agg canvas (no display needed).

    Args:
        config: the rules (map size, radii, target size, rover size).
        size_px: side of the square picture in pixels.
        human: show the picture in a window instead of (only) returning it.
    """

    def __init__(self, config: EnvConfig, size_px: int = 600, human: bool = False,
                 guarded_radius_m: float | None = None) -> None:
        self._mpl = mpl = _matplotlib(pyplot=human)
        if human:
            self._fig = mpl.plt.figure(figsize=(6, 6), dpi=size_px / 6)
        else:
            self._fig = mpl.Figure(figsize=(6, 6), dpi=size_px / 6)
            mpl.FigureCanvasAgg(self._fig)
        self._matplotlib = mpl.matplotlib
        self._human = human
        self.config = config
        self.guarded_radius_m = config.guarded_radius_m if guarded_radius_m is None else guarded_radius_m

    def draw(self, scenario: Scenario | None, trail: NDArray[np.float64], steps: int = 0,
             title: str | None = None) -> NDArray[np.uint8]:
        """Render and return an ``(H, W, 3)`` uint8 picture; ``trail`` is ``(T, 2)`` positions."""
        mpl = self._mpl
        to_rgba, Line2D, Circle, Patch, Rectangle = mpl.to_rgba, mpl.Line2D, mpl.Circle, mpl.Patch, mpl.Rectangle
        cfg = self.config
        fig = self._fig
        fig.clear()
        ax = fig.add_axes((0.09, 0.11, 0.86, 0.83))
        ax.set_facecolor(SOIL)
        ax.set_xlim(-0.5, cfg.map_size_m + 0.5)
        ax.set_ylim(-0.5, cfg.map_size_m + 0.5)
        ax.set_aspect("equal")
        ax.set_xticks(np.arange(0, cfg.map_size_m + 0.1, 5))
        ax.set_yticks(np.arange(0, cfg.map_size_m + 0.1, 5))
        ax.grid(color=SOIL_GRID, linewidth=0.6)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.add_patch(Rectangle((0, 0), cfg.map_size_m, cfg.map_size_m, fill=False, edgecolor="#3b2a1a", linewidth=1.5))
        if scenario is not None:
            for c in scenario.boulders:
                ax.add_patch(Circle(c, self.guarded_radius_m, facecolor=to_rgba(GUARD, 0.12),
                                    edgecolor=to_rgba(GUARD, 0.8), linestyle="--", linewidth=1.0))
                ax.add_patch(Circle(c, cfg.boulder_radius_m, facecolor=BOULDER, edgecolor="#2d2019", linewidth=1.0))
            h = cfg.target_half_size_m
            ax.add_patch(Rectangle(scenario.target - h, 2 * h, 2 * h, facecolor=TARGET, alpha=0.55,
                                   edgecolor=TARGET, linewidth=1.5))
            ax.plot(*scenario.rover, marker="o", color=TRAIL, markersize=4, linestyle="none")
        trail = np.asarray(trail, dtype=np.float64).reshape(-1, 2)
        if len(trail):
            ax.plot(trail[:, 0], trail[:, 1], color=TRAIL, linewidth=1.6)
            heading = trail[-1] - trail[-2] if len(trail) > 1 else np.array([1.0, 0.0])
            angle = float(np.degrees(np.arctan2(heading[1], heading[0]))) if np.any(heading) else 0.0
            s = cfg.rover_size_m
            body = Rectangle(trail[-1] - s / 2, s, s, facecolor=ROVER, edgecolor="white", linewidth=1.0, alpha=0.9)
            body.set_transform(self._matplotlib.transforms.Affine2D().rotate_deg_around(*trail[-1], angle)
                               + ax.transData)
            ax.add_patch(body)
            ax.annotate("", xy=trail[-1] + 0.9 * s * np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))]),
                        xytext=trail[-1], arrowprops={"arrowstyle": "-|>", "color": "white", "linewidth": 1.2})
        ax.legend(handles=[
            Patch(facecolor=BOULDER, label="boulder"),
            Patch(facecolor=to_rgba(GUARD, 0.12), edgecolor=GUARD, linestyle="--",
                  label=f"guarded radius {self.guarded_radius_m:.2f} m"),
            Patch(facecolor=to_rgba(TARGET, 0.55), edgecolor=TARGET, label="target"),
            Patch(facecolor=ROVER, label="rover"),
            Line2D([], [], color=TRAIL, marker="o", markersize=3, label="trail from start"),
        ], loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=5, fontsize=7, frameon=False)
        ax.set_title(title or f"marsnav — step {steps}", fontsize=11)
        fig.canvas.draw()
        frame = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        if self._human:
            mpl.plt.pause(0.001)
        return frame

    def close(self) -> None:
        if self._human:
            self._mpl.plt.close(self._fig)
        self._fig = None
