"""The course's lecture rover ``rover_blue``, as data: its links, joints, masses and outline.

One source for the SDF generator, the MuJoCo model's sanity checks, the deployment margin of
the safety filter and the drawings. How fast it may move (DiffDrive's limits) is a setting of
the system configuration (:mod:`marsnav.system`), not a fact of the rover. Poses are
``(x, y, z, roll, pitch, yaw)`` in metres and radians, relative to the frame named beside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CHASSIS_POSE_IN_MODEL = (0.5, 0.0, 0.4, 0.0, 0.0, 0.0)
CHASSIS_SIZE_M = (2.0, 1.0, 0.5)
CHASSIS_MASS_KG = 1.14395
CHASSIS_INERTIA = {"ixx": 0.095329, "iyy": 0.381317, "izz": 0.476646}

WHEEL_RADIUS_M = 0.4
WHEEL_LENGTH_M = 0.2
WHEEL_MASS_KG = 1.0
WHEEL_INERTIA = {"ixx": 0.043333, "iyy": 0.043333, "izz": 0.08}
LEFT_WHEEL_POSE_IN_CHASSIS = (-0.5, 0.6, 0.0, -1.5707, 0.0, 0.0)
RIGHT_WHEEL_POSE_IN_CHASSIS = (-0.5, -0.6, 0.0, -1.5707, 0.0, 0.0)
WHEEL_SEPARATION_M = 1.2

CASTER_FRAME_IN_CHASSIS = (0.8, 0.0, -0.2, 0.0, 0.0, 0.0)
CASTER_RADIUS_M = 0.2
CASTER_MASS_KG = 1.0
CASTER_INERTIA = {"ixx": 0.016, "iyy": 0.016, "izz": 0.016}


@dataclass(frozen=True)
class Footprint:
    """The rover seen from above, relative to the model origin (the reference point: the
    midpoint of the wheel axle on the ground, which the pose publisher reports). Each part is a
    rectangle ``(x_min, x_max, y_min, y_max)`` (chassis, wheels) or a circle ``(x, y, r)``."""

    rectangles: tuple[tuple[float, float, float, float], ...]
    circles: tuple[tuple[float, float, float], ...]

    @property
    def circumradius_m(self) -> float:
        """Largest distance from the reference point to any part of the rover (1.58 m, the
        chassis nose corners): a boulder edge farther than this can never touch the rover."""
        corners = [math.hypot(x, y) for x0, x1, y0, y1 in self.rectangles for x in (x0, x1) for y in (y0, y1)]
        rims = [math.hypot(x, y) + r for x, y, r in self.circles]
        return max(corners + rims)


def footprint() -> Footprint:
    """The plan-view outline of chassis, wheels and caster around the model origin."""
    cx, cy = CHASSIS_POSE_IN_MODEL[:2]
    length, width, _ = CHASSIS_SIZE_M
    chassis = (cx - length / 2, cx + length / 2, cy - width / 2, cy + width / 2)
    wheels = []
    for pose in (LEFT_WHEEL_POSE_IN_CHASSIS, RIGHT_WHEEL_POSE_IN_CHASSIS):
        x, y = cx + pose[0], cy + pose[1]
        wheels.append((x - WHEEL_RADIUS_M, x + WHEEL_RADIUS_M, y - WHEEL_LENGTH_M / 2, y + WHEEL_LENGTH_M / 2))
    caster = (cx + CASTER_FRAME_IN_CHASSIS[0], cy + CASTER_FRAME_IN_CHASSIS[1], CASTER_RADIUS_M)
    return Footprint(rectangles=(chassis, *wheels), circles=(caster,))


# --- names, colours and topics of the world file ----------------------------------------------------

MODEL_NAME = "rover_blue"
CHASSIS_LINK = "chassis"
LEFT_WHEEL_LINK = "left_wheel"
RIGHT_WHEEL_LINK = "right_wheel"
CASTER_LINK = "caster"
CASTER_FRAME = "caster_frame"
LEFT_WHEEL_JOINT = "left_wheel_joint"
RIGHT_WHEEL_JOINT = "right_wheel_joint"
CASTER_JOINT = "caster_wheel"
WHEEL_AXIS_IN_MODEL = (0.0, 1.0, 0.0)
"""Both wheel joints turn about the model's +y axis: a positive wheel speed drives the rover +x."""

CHASSIS_RGBA = (0.0, 0.0, 1.0, 1.0)
WHEEL_RGBA = (1.0, 0.0, 0.0, 1.0)
CASTER_RGBA = (0.0, 1.0, 0.0, 1.0)

CMD_VEL_TOPIC = "/rover_blue_cmd_vel"
POSE_TOPIC = f"/model/{MODEL_NAME}/pose"
"""PosePublisher does not take a topic: it publishes on ``<scoped model name>/pose``."""
