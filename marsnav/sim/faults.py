"""Physics faults: the simulation itself failed, whatever the rover did.

A diverging state (non-finite, or flung far off the map by an exploding solve) is not an event
of the episode such as ``out_of_bounds``: it says nothing about the policy or the filter, only
that the physics stopped being physics. Both engines raise these (MuJoCo:
:mod:`marsnav.sim.simulation`, DART: :mod:`marsnav.sim.dart`), and ``marsnav sim`` turns them
into one line and exit 1. They are ``RuntimeError``\\ s, as a failed run is.
"""

from __future__ import annotations


class PhysicsFault(RuntimeError):
    """The physics engine could not go on stepping (an internal error of the engine, or a world
    that failed earlier and refuses further steps); the message names the world and the time."""


class PhysicsDivergence(PhysicsFault):
    """The simulated state diverged: non-finite or huge positions, velocities or accelerations."""
