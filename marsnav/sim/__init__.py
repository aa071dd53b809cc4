"""Fidelity F2: the SDF world in MuJoCo physics, with DiffDrive, PosePublisher and video.

Public entry points: :func:`load_world` (→ :class:`Simulation` with ``apply``, ``advance``,
``pose``, ``contacts``, ``render``, ``close``), :func:`rollout_f2` (episodes → ``EpisodeBatch``)
and :func:`run_episode` (one episode with log, plots and MP4).
"""

from marsnav.sim import _gl  # noqa: F401  (first: MuJoCo reads MUJOCO_GL when it is imported)
from marsnav.sim.episode import run_episode
from marsnav.sim.mjcf import DEFAULT_PHYSICS, PhysicsOptions, build_mjcf
from marsnav.sim.rollout import rollout_f2, simulate_scenario
from marsnav.sim.simulation import Contact, Simulation, load_world, load_world_text

__all__ = ["DEFAULT_PHYSICS", "Contact", "PhysicsOptions", "Simulation", "build_mjcf", "load_world",
           "load_world_text", "rollout_f2", "run_episode", "simulate_scenario"]
