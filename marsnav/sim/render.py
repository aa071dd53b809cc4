"""Single offscreen frames of the whole map (:meth:`Simulation.render`, ``render_state``). The
episodes' films, and the one MP4 writer, are :mod:`marsnav.sim.filmmaker`'s.

MuJoCo renders through OSMesa (``MUJOCO_GL=osmesa``, software, works on any machine) or EGL.
The camera looks down on the map centre from high up and slightly south, so that the whole
25 × 25 m map, the boulders' height and the rover's orientation are all visible; the rover's
trail is drawn as a chain of thin capsules added to the scene.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from marsnav.sim.overlay import simplify_indices

TRAIL_RGBA = np.array([1.0, 0.95, 0.1, 1.0], dtype=np.float32)
TRAIL_WIDTH_M = 0.08
TRAIL_HEIGHT_M = 0.03
TRAIL_TOLERANCE_M = TRAIL_WIDTH_M / 4
"""Trail points closer than this to the line through their neighbours are not drawn: the
rover's path is mostly straight legs, and every capsule costs a draw call."""
OFFSCREEN_SAMPLES = 0
"""Multisampling of the offscreen buffer. Software GL (OSMesa/llvmpipe) spends most of a
frame resolving 4x multisampling (MuJoCo's default); without it a frame is several times
faster, and a top-down map view at 640x480 loses little."""
EXPENSIVE_EFFECTS = ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX")
"""Render flags switched off: shadows, reflections and the skybox cost frame time and say
nothing about where the rover is."""


class MapCamera:
    """Renders frames of a model with a fixed overview camera.

    Args:
        model: the MuJoCo model (its offscreen buffer must be at least ``width × height``).
        width, height: frame size in pixels.
        world: the parsed world (its ground plane sets what the camera frames).
    """

    def __init__(self, model, width: int, height: int, world=None) -> None:  # noqa: ANN001
        import mujoco  # the GL backend was chosen by marsnav.sim._gl on package import

        self._mujoco = mujoco
        self.size = (width, height)
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"render size {width}×{height} exceeds the offscreen buffer "
                             f"{model.vis.global_.offwidth}×{model.vis.global_.offheight}")
        model.vis.quality.offsamples = OFFSCREEN_SAMPLES  # read once, when the GL context is made
        self.renderer = mujoco.Renderer(model, height=height, width=width, max_geom=20000)
        for flag in EXPENSIVE_EFFECTS:
            self.renderer.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        self.camera = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, self.camera)
        centre, extent = self._map_extent(world)
        # Looking down 75° from the horizontal (a little perspective: boulders read as
        # cylinders), from far enough that the near edge, which perspective enlarges, still fits
        # the 45° vertical field of view.
        self.camera.lookat[:] = (centre[0], centre[1] - 0.02 * extent, 0.0)
        self.camera.distance = 1.55 * extent
        self.camera.azimuth = 90.0
        self.camera.elevation = -75.0

    @staticmethod
    def _map_extent(world) -> tuple[tuple[float, float], float]:  # noqa: ANN001
        if world is not None:
            for model in world.models.values():
                for link in model.links.values():
                    for shape in link.collisions:
                        if shape.geometry.kind == "plane":
                            x, y = shape.pose.translation[:2]
                            return (float(x), float(y)), float(max(shape.geometry.size))
        return (12.5, 12.5), 25.0

    def frame(self, data, trail: Sequence[tuple[float, float]] = ()) -> NDArray[np.uint8]:  # noqa: ANN001
        """The current scene, with ``trail`` (world ``(x, y)`` points, m) drawn on the ground."""
        mujoco = self._mujoco
        self.renderer.update_scene(data, camera=self.camera)
        scene = self.renderer.scene
        points = simplify(np.asarray(trail, dtype=np.float64).reshape(-1, 2), TRAIL_TOLERANCE_M)
        room = scene.maxgeom - scene.ngeom
        if len(points) > room + 1:  # keep the whole path by thinning it evenly
            points = points[np.linspace(0, len(points) - 1, room + 1).round().astype(int)]
        for a, b in zip(points[:-1], points[1:]):
            if np.allclose(a, b):
                continue
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                                np.eye(3).ravel(), TRAIL_RGBA)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, TRAIL_WIDTH_M,
                                 np.array([a[0], a[1], TRAIL_HEIGHT_M]), np.array([b[0], b[1], TRAIL_HEIGHT_M]))
            scene.ngeom += 1
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


def simplify(points: NDArray[np.float64], tolerance_m: float) -> NDArray[np.float64]:
    """The polyline ``points (n, 2)`` with the points that lie within ``tolerance_m`` of the
    segment between their kept neighbours removed (Ramer-Douglas-Peucker; the ends are kept;
    :func:`marsnav.sim.overlay.simplify_indices`)."""
    return points[simplify_indices(points, tolerance_m)]
