"""One physical contact of the rover with an obstacle, as both engines report it.

Defined once, here, for MuJoCo (:mod:`marsnav.sim.simulation`) and DART (:mod:`marsnav.sim.dart`)
alike; this module imports neither engine, so the DART back end runs without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Contact:
    """The start of one touch between a rover link and an obstacle.

    An obstacle is any collision shape of any model other than the rover, except the ground
    plane: a boulder, and just as well a model the world check would refuse (a box, an offset
    cylinder, a model with any name), so that a world run with ``--allow-unguarded-world``
    reports every touch.
    """

    time_s: float
    boulder: str
    """The obstacle's model name (``boulder_3``, or ``rock_7``: whatever the world calls it)."""
    link: str
    """Rover link that touched it (``chassis``, ``left_wheel``, ...)."""
    position: tuple[float, float, float]
    """Contact point in the world (m)."""
    penetration_m: float
