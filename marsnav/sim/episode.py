"""The film of a physics episode, rendered after it from the simulation's recorded states (so it
costs the control loop nothing): :mod:`marsnav.sim.filmmaker` draws the frames the schedule of
:mod:`marsnav.sim.film` interpolates. The episode itself, with its log, plots and summary, is
:func:`marsnav.compose.episode.run_episode`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marsnav.sim.film import DEFAULT_FILM, CycleMarks, FilmSettings, RecordedStates
from marsnav.sim.filmmaker import film_scene, film_source, make_film
from marsnav.system.config import SystemConfig


def render_video(sim: Any, path: Path, config: SystemConfig, film: FilmSettings = DEFAULT_FILM,  # noqa: ANN401
                 decisions: CycleMarks | None = None, title: str = "marsnav", scenario: Any = None) -> Any:  # noqa: ANN401
    """The film of a simulation's recorded states (:meth:`Simulation.record_states`, MuJoCo or
    DART) at ``path``; returns its :class:`marsnav.sim.filmmaker.FilmResult`.

    Args:
        sim: the simulation (its ``world``, ``states`` and ``trail``).
        config: the configuration the episode ran with: the boulder radius and the filter's
            guarded radius (``config.derived``; no disks without a filter) of the overlay.
        film: fps, size, speed and camera.
        decisions: the cycles' ``w_nom``, ``w*`` and interventions (None: no arrows).
        title: the top-right caption.
        scenario: the boulders to mark (None: the world's, ``sim.scenario()``).
    """
    source = film_source(sim.world, film.size)
    scene = film_scene(scenario if scenario is not None else sim.scenario(), config.env.boulder_radius_m,
                       config.derived.guarded_radius_m, source,
                       decisions if decisions is not None else CycleMarks.empty(), sim.trail, title)
    return make_film(source, RecordedStates.of(sim.states), scene, path, film)
