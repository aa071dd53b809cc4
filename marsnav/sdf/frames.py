"""Rigid transforms for SDFormat poses: ``X_AB`` maps coordinates in frame B to frame A.

SDFormat writes a pose as ``x y z roll pitch yaw`` (metres, radians unless ``degrees="true"``);
the rotation is ``Rz(yaw)·Ry(pitch)·Rx(roll)`` (extrinsic roll, then pitch, then yaw about the
fixed axes), which is what Gazebo and ``gz::math::Pose3d`` use. ``rotation_format="quat_xyzw"``
gives ``x y z qx qy qz qw`` instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


def rotation_rpy(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """``Rz(yaw)·Ry(pitch)·Rx(roll)``, shape ``(3, 3)``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rotation_quat(qx: float, qy: float, qz: float, qw: float) -> NDArray[np.float64]:
    """Rotation matrix of a quaternion (normalised first; a zero quaternion is an error)."""
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if n == 0.0:
        raise ValueError("a zero quaternion is not a rotation")
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True, eq=False)
class Transform:
    """A rigid transform ``X_AB``: ``rotation`` (3, 3) and ``translation`` (3,) in metres.

    ``X_AB @ X_BC = X_AC``; ``X_AB.apply(p_B) = p_A``.
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]

    @staticmethod
    def identity() -> Transform:
        return Transform(np.eye(3), np.zeros(3))

    @staticmethod
    def from_xyz_rpy(x: float, y: float, z: float, roll: float = 0.0, pitch: float = 0.0,
                     yaw: float = 0.0) -> Transform:
        return Transform(rotation_rpy(roll, pitch, yaw), np.array([x, y, z], dtype=np.float64))

    def __matmul__(self, other: Transform) -> Transform:
        return Transform(self.rotation @ other.rotation,
                         self.rotation @ other.translation + self.translation)

    def inverse(self) -> Transform:
        rt = self.rotation.T
        return Transform(rt, -rt @ self.translation)

    def apply(self, point: ArrayLike) -> NDArray[np.float64]:
        """Map a point (3,) from the inner frame to the outer frame."""
        return self.rotation @ np.asarray(point, dtype=np.float64) + self.translation

    def rpy(self) -> tuple[float, float, float]:
        """``(roll, pitch, yaw)`` of the rotation, radians (yaw in ``(-π, π]``)."""
        r = self.rotation
        pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
        if abs(r[2, 0]) < 1.0 - 1e-12:
            roll = math.atan2(r[2, 1], r[2, 2])
            yaw = math.atan2(r[1, 0], r[0, 0])
        else:  # gimbal lock: put the whole rotation about z into yaw
            roll = 0.0
            yaw = math.atan2(-r[0, 1], r[1, 1])
        return roll, pitch, yaw

    def quaternion_wxyz(self) -> NDArray[np.float64]:
        """Unit quaternion ``(w, x, y, z)`` (MuJoCo's order), with ``w >= 0``."""
        r = self.rotation
        trace = r[0, 0] + r[1, 1] + r[2, 2]
        if trace > 0:
            s = 2.0 * math.sqrt(trace + 1.0)
            q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
            q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif r[1, 1] > r[2, 2]:
            s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
            q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
            q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
        quat = np.array(q)
        quat /= np.linalg.norm(quat)
        return quat if quat[0] >= 0 else -quat

    def __repr__(self) -> str:
        roll, pitch, yaw = self.rpy()
        x, y, z = self.translation.tolist()
        return f"Transform(xyz=({x:.6g}, {y:.6g}, {z:.6g}), rpy=({roll:.6g}, {pitch:.6g}, {yaw:.6g}))"
