"""Fidelity F2: the SDF world in MuJoCo physics, with DiffDrive, PosePublisher and video."""

from marsnav.sim import _gl  # noqa: F401  (first: MuJoCo reads MUJOCO_GL on import)
from marsnav.sim.mjcf import PhysicsOptions, build_mjcf
from marsnav.sim.simulation import Contact, Simulation, load_world, load_world_text

__all__ = ["Contact", "PhysicsOptions", "Simulation", "build_mjcf", "load_world", "load_world_text"]

from marsnav.sim.episode import run_episode  # noqa: E402
from marsnav.sim.rollout import rollout_f2, simulate_scenario  # noqa: E402

__all__ += ["rollout_f2", "run_episode", "simulate_scenario"]
