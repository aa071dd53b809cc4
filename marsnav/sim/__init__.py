"""Fidelity F2: the SDF world in physics, with DiffDrive, PosePublisher, contacts and video.

Public entry points: :func:`load_world` (→ :class:`Simulation` with ``apply``, ``advance``,
``pose``, ``contacts``, ``render``, ``close``), :class:`PhysicsPlant` (F2's plant of the closed
loop) and :func:`run_episode` (one episode with log, plots and MP4).
"""

from marsnav.sim import _gl  # noqa: F401  (first: MuJoCo reads MUJOCO_GL when it is imported)
from marsnav.sim.episode import run_episode
from marsnav.sim.mjcf import DEFAULT_PHYSICS, PhysicsOptions, build_mjcf
from marsnav.sim.plant import PHYSICS_ENGINES, PhysicsPlant, physics_plant
from marsnav.sim.simulation import Contact, Simulation, load_world, load_world_text

__all__ = ["DEFAULT_PHYSICS", "PHYSICS_ENGINES", "Contact", "PhysicsOptions", "PhysicsPlant", "Simulation",
           "build_mjcf", "load_world", "load_world_text", "physics_plant", "run_episode"]
