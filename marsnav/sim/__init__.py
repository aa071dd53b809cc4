"""Fidelity F2: the SDF world in physics, with DiffDrive, PosePublisher, contacts and video.

Public entry points: :func:`load_world` (→ :class:`Simulation` with ``apply``, ``advance``,
``pose``, ``contacts``, ``render``, ``close``), :class:`PhysicsPlant` (F2's plant of the closed
loop) and :func:`~marsnav.sim.episode.render_video` (an episode's MP4). One episode with its log,
plots and MP4 is :func:`marsnav.compose.episode.run_episode`.

The names are imported on first use, so that the DART engine (:mod:`marsnav.sim.dart`, a native
library) runs without MuJoCo installed: only the MuJoCo engine and the videos need it.
"""

from importlib import import_module
from typing import Any

from marsnav.sim import _gl  # noqa: F401  (first: MuJoCo reads MUJOCO_GL when it is imported)

_HOMES = {
    "DEFAULT_PHYSICS": "mjcf", "PhysicsOptions": "mjcf", "build_mjcf": "mjcf",
    "PHYSICS_ENGINES": "plant", "PhysicsPlant": "plant", "physics_plant": "plant",
    "Contact": "contact", "PhysicsFault": "faults", "PhysicsDivergence": "faults",
    "Simulation": "simulation", "load_world": "simulation",
    "load_world_text": "simulation",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:  # noqa: ANN401 - whatever the named module holds
    if name not in _HOMES:
        raise AttributeError(f"module 'marsnav.sim' has no attribute {name!r}")
    return getattr(import_module(f"marsnav.sim.{_HOMES[name]}"), name)
