"""What a film draws over the world, in the world (in perspective, hidden by the boulders like
the things they mark) and on the frame.

* Marks that never move are painted into the ground's texture once per film
  (:func:`paint_marks`): the filter's guarded disks (a translucent red disk and its rim), the
  shadows of the boulders and the map's edge. Drawn as scene geoms they cost a 720p frame 15 ms
  of software GL (six large translucent disks are blended pixel by pixel, and a rim is 32 line
  draws); painted, nothing.
* Marks that move are MuJoCo scene geoms added after ``mjv_updateScene`` (:func:`add_moving_marks`,
  :func:`add_shadow`): the rover's trail (GL lines: a capsule costs about 0.2 ms of a frame, a
  line next to nothing), the commanded and filtered velocities of the cycle in force as arrows
  from the rover, and the rover's shadow.
* Text and the map inset are drawn on the numpy frame with Pillow (:func:`draw_panel`,
  :func:`draw_inset`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env.rules import segment_distance

GUARD_FILL_RGBA = (0.85, 0.12, 0.08, 0.22)
GUARD_RIM_RGBA = (1.0, 0.25, 0.12, 0.9)
BORDER_RGBA = (1.0, 0.85, 0.35, 0.8)
TRAIL_RGBA = (1.0, 0.93, 0.15, 1.0)
NOMINAL_RGBA = (0.55, 0.8, 1.0, 1.0)
FILTERED_RGBA = (0.2, 0.95, 0.35, 1.0)
ACTIVE_RGBA = (1.0, 0.55, 0.05, 1.0)
"""``w_nom`` light blue; ``w*`` green, orange while the filter acts: the colours the panel names."""
RIM_WIDTH_M = 0.05
BORDER_WIDTH_M = 0.06
"""Painted line widths: 4 texels of the ground texture, a few pixels of the chase view."""
SHADOW_DARKEN = 0.42
"""A shadow takes this share of the sunlit ground's light away (the sun's share, roughly: the
ambient light stays)."""
SHADOW_RGBA = (0.12, 0.05, 0.02, SHADOW_DARKEN)
SHADOW_Z_M = 0.002
TRAIL_Z_M = 0.03
"""Heights of the moving ground marks: above the ground and the target pad (its top is at
0.02 m), below anything of the rover."""
LINE_PX = 3.0
ARROW_SECONDS = 4.0
"""An arrow is the velocity times this (m): 2 m at the rover's 0.5 m/s, longer than the rover
is wide, short enough to stay on screen in the chase view."""
ARROW_WIDTH_M = 0.07
ARROW_CLEARANCE_M = 0.25
"""Arrows fly this far above the rover's highest point, so the body never hides them."""


@dataclass(frozen=True)
class MapMarks:
    """The static things a film marks: ``boulders`` ``(k, 2)`` centres, their radius, the filter's
    guarded radius (None: no filter, no disks), the map's ``bounds`` ``(x0, y0, x1, y1)``."""

    boulders: NDArray[np.float64]
    boulder_radius_m: float
    guarded_radius_m: float | None
    bounds: tuple[float, float, float, float]

    def nearest_edge_m(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance from each point ``(F, 2)`` to the nearest boulder's edge (m; inf without boulders)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not len(self.boulders):
            return np.full(len(xy), np.inf)
        d = np.linalg.norm(xy[:, None, :] - self.boulders[None, :, :], axis=2)
        return d.min(axis=1) - self.boulder_radius_m


def simplify_indices(points: NDArray[np.float64], tolerance_m: float) -> NDArray[np.int64]:
    """Indices of the polyline ``(n, 2)`` kept by Ramer-Douglas-Peucker (the ends always): each
    dropped point lies within ``tolerance_m`` of the segment between its kept neighbours."""
    n = len(points)
    if n < 3:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, n - 1)]
    while stack:
        first, last = stack.pop()
        if last - first < 2:
            continue
        distance = segment_distance(points[first], points[last], points[first + 1:last])
        worst = int(np.argmax(distance))
        if distance[worst] > tolerance_m:
            split = first + 1 + worst
            keep[split] = True
            stack += [(first, split), (split, last)]
    return np.flatnonzero(keep)


class GeomSink:
    """Adds geoms to a ``mujoco.MjvScene`` until it is full (then silently no more: a film frame
    without its last marks beats no film)."""

    def __init__(self, scene: Any) -> None:  # noqa: ANN401 - a mujoco.MjvScene
        import mujoco  # extra ``sim``: the one import of MuJoCo here

        self._mujoco = mujoco
        self.scene = scene
        self._eye = np.eye(3).ravel()
        self._zero = np.zeros(3)

    def _next(self, kind: int, rgba: tuple[float, ...]) -> Any:  # noqa: ANN401
        scene = self.scene
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        self._mujoco.mjv_initGeom(geom, kind, self._zero, self._zero, self._eye, np.asarray(rgba, dtype=np.float32))
        scene.ngeom += 1
        return geom

    def line(self, a: NDArray[np.float64], b: NDArray[np.float64], rgba: tuple[float, ...], width_px: float) -> None:
        geom = self._next(self._mujoco.mjtGeom.mjGEOM_LINE, rgba)
        if geom is not None:
            self._mujoco.mjv_connector(geom, self._mujoco.mjtGeom.mjGEOM_LINE, width_px, a, b)

    def polyline(self, points: NDArray[np.float64], z: float, rgba: tuple[float, ...], width_px: float) -> None:
        for a, b in zip(points[:-1], points[1:]):
            if a[0] != b[0] or a[1] != b[1]:
                self.line(np.array([a[0], a[1], z]), np.array([b[0], b[1], z]), rgba, width_px)

    def arrow(self, a: NDArray[np.float64], b: NDArray[np.float64], rgba: tuple[float, ...], width_m: float) -> None:
        geom = self._next(self._mujoco.mjtGeom.mjGEOM_ARROW, rgba)
        if geom is not None:
            self._mujoco.mjv_connector(geom, self._mujoco.mjtGeom.mjGEOM_ARROW, width_m, a, b)

    def ellipse(self, centre: NDArray[np.float64], semi_axes: tuple[float, float], angle_rad: float, z: float,
                rgba: tuple[float, ...]) -> None:
        geom = self._next(self._mujoco.mjtGeom.mjGEOM_ELLIPSOID, rgba)
        if geom is not None:
            c, s = math.cos(angle_rad), math.sin(angle_rad)
            geom.size[:] = (semi_axes[0], semi_axes[1], 0.001)
            geom.pos[:] = (centre[0], centre[1], z)
            geom.mat[:] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

@dataclass(frozen=True)
class Shadow:
    """A drawn shadow: an ellipse on the ground, ``centre`` (m), ``semi_axes`` (m) and the
    direction of its first axis (rad)."""

    centre: tuple[float, float]
    semi_axes: tuple[float, float]
    angle_rad: float


def cast_shadow(centre: NDArray[np.float64], half_length_m: float, half_width_m: float, yaw_rad: float,
                height_m: float, sun_dir: tuple[float, float, float]) -> Shadow:
    """The shadow of a body of plan ``half_length × half_width`` (m, its long axis along
    ``yaw_rad``) and ``height_m`` standing at ``centre``, under the sun shining along ``sun_dir``:
    the ellipse spanning its footprint and the footprint moved by the top's offset
    ``height · (dx, dy) / -dz``."""
    dx, dy, dz = sun_dir
    offset = height_m / max(-dz, 1e-3) * np.array([dx, dy])
    reach = float(np.hypot(*offset))
    if reach < 1e-9:
        return Shadow((float(centre[0]), float(centre[1])), (half_length_m, half_width_m), yaw_rad)
    along = math.atan2(offset[1], offset[0])
    # The footprint's half-extent along and across the shadow's direction.
    c, s = abs(math.cos(along - yaw_rad)), abs(math.sin(along - yaw_rad))
    extent_along = half_length_m * c + half_width_m * s
    extent_across = half_length_m * s + half_width_m * c
    mid = np.asarray(centre, dtype=np.float64) + offset / 2
    return Shadow((float(mid[0]), float(mid[1])), (reach / 2 + extent_along, extent_across), along)


def add_shadow(scene: Any, shadow: Shadow) -> None:  # noqa: ANN401 - mujoco.MjvScene
    """A moving body's shadow (the rover's), as a translucent ellipse on the ground."""
    GeomSink(scene).ellipse(np.asarray(shadow.centre), shadow.semi_axes, shadow.angle_rad, SHADOW_Z_M, SHADOW_RGBA)


@dataclass(frozen=True)
class Caster:
    """A shape that stands on the ground and casts a shadow: its plan (``centre`` (m), half length
    and half width along ``yaw_rad``; a cylinder is a square of its radius, whose shadow is drawn
    round) and its top's height (m)."""

    centre: tuple[float, float]
    half_length_m: float
    half_width_m: float
    yaw_rad: float
    height_m: float
    round: bool


def _coverage(signed_distance_m: NDArray[np.float64], texel_m: float) -> NDArray[np.float64]:
    """Antialiased coverage of a shape from the signed distance of texel centres to its edge."""
    return np.clip(0.5 - signed_distance_m / texel_m, 0.0, 1.0)


def _blend(rgb: NDArray[np.float64], rows: slice, cols: slice, colour: tuple[float, ...],
           alpha: NDArray[np.float64]) -> None:
    a = alpha[..., None]
    rgb[rows, cols] = rgb[rows, cols] * (1 - a) + np.asarray(colour[:3]) * a


def paint_marks(rgb: NDArray[np.float64], bounds: tuple[float, float, float, float], marks: MapMarks,
                casters: tuple[Caster, ...], sun_dir: tuple[float, float, float]) -> None:
    """Paint the static marks (module docstring) into a ground texture ``rgb`` ``(H, W, 3)`` in
    [0, 1] that covers ``bounds`` ``(x0, y0, x1, y1)``, row 0 at ``y1`` (MuJoCo's texture rows
    run from the plane's +y edge), column 0 at ``x0``. Shadows fall along ``sun_dir``."""
    height, width = rgb.shape[:2]
    x0, y0, x1, y1 = bounds
    texel = (x1 - x0) / width

    def window(cx: float, cy: float, reach: float) -> tuple[slice, slice, NDArray[np.float64], NDArray[np.float64]]:
        c0, c1 = (int(np.clip(math.floor((v - x0) / texel), 0, width)) for v in (cx - reach, cx + reach + texel))
        r0, r1 = (int(np.clip(math.floor((y1 - v) / texel), 0, height)) for v in (cy + reach, cy - reach - texel))
        xs = x0 + (np.arange(c0, c1) + 0.5) * texel
        ys = y1 - (np.arange(r0, r1) + 0.5) * texel
        return slice(r0, r1), slice(c0, c1), xs[None, :], ys[:, None]

    dx, dy, dz = sun_dir
    for caster in casters:
        offset = caster.height_m / max(-dz, 1e-3) * np.array([dx, dy])
        start = np.asarray(caster.centre, dtype=np.float64)
        end = start + offset
        reach = float(np.hypot(*offset)) + math.hypot(caster.half_length_m, caster.half_width_m) + 2 * texel
        rows, cols, xs, ys = window(*(start + offset / 2), reach)
        if caster.round:  # a cylinder's shadow: its disk swept from the base to the top's image
            seg = end - start
            t = np.clip(((xs - start[0]) * seg[0] + (ys - start[1]) * seg[1]) / max(seg @ seg, 1e-12), 0, 1)
            distance = np.hypot(xs - start[0] - t * seg[0], ys - start[1] - t * seg[1]) - caster.half_length_m
        else:  # a box's: the union of its footprint's translates, sampled along the offset
            c, s = math.cos(caster.yaw_rad), math.sin(caster.yaw_rad)
            distance = np.full(np.broadcast_shapes(xs.shape, ys.shape), np.inf)
            for f in np.linspace(0.0, 1.0, 9):
                px, py = xs - start[0] - f * offset[0], ys - start[1] - f * offset[1]
                u, v = np.abs(c * px + s * py) - caster.half_length_m, np.abs(-s * px + c * py) - caster.half_width_m
                box = np.hypot(np.maximum(u, 0), np.maximum(v, 0)) + np.minimum(np.maximum(u, v), 0)
                distance = np.minimum(distance, box)
        rgb[rows, cols] *= (1 - SHADOW_DARKEN * _coverage(distance, texel))[..., None]
    if marks.guarded_radius_m is not None:
        radius = float(marks.guarded_radius_m)
        for cx, cy in marks.boulders:
            rows, cols, xs, ys = window(cx, cy, radius + RIM_WIDTH_M + 2 * texel)
            distance = np.hypot(xs - cx, ys - cy)
            _blend(rgb, rows, cols, GUARD_FILL_RGBA, GUARD_FILL_RGBA[3] * _coverage(distance - radius, texel))
            rim = np.abs(distance - radius) - RIM_WIDTH_M / 2
            _blend(rgb, rows, cols, GUARD_RIM_RGBA, GUARD_RIM_RGBA[3] * _coverage(rim, texel))
    # The map's edge: four bands (the rest of the texture is untouched, so not computed).
    bx0, by0, bx1, by1 = marks.bounds
    band = BORDER_WIDTH_M + 2 * texel
    for cx, cy, hx, hy in (((bx0 + bx1) / 2, by0, (bx1 - bx0) / 2 + band, band),
                           ((bx0 + bx1) / 2, by1, (bx1 - bx0) / 2 + band, band),
                           (bx0, (by0 + by1) / 2, band, (by1 - by0) / 2 - band),
                           (bx1, (by0 + by1) / 2, band, (by1 - by0) / 2 - band)):
        c0, c1 = (int(np.clip(math.floor((v - x0) / texel), 0, width)) for v in (cx - hx, cx + hx))
        r0, r1 = (int(np.clip(math.floor((y1 - v) / texel), 0, height)) for v in (cy + hy, cy - hy))
        xs = x0 + (np.arange(c0, c1) + 0.5)[None, :] * texel
        ys = y1 - (np.arange(r0, r1) + 0.5)[:, None] * texel
        inside = np.minimum(np.minimum(xs - bx0, bx1 - xs), np.minimum(ys - by0, by1 - ys))
        _blend(rgb, slice(r0, r1), slice(c0, c1), BORDER_RGBA,
               BORDER_RGBA[3] * _coverage(np.abs(inside) - BORDER_WIDTH_M / 2, texel))


def add_moving_marks(scene: Any, trail: NDArray[np.float64], rover_xy: NDArray[np.float64],  # noqa: ANN401
                     arrow_z_m: float, nominal: NDArray[np.float64] | None,
                     filtered: NDArray[np.float64] | None, active: bool, trail_px: float = LINE_PX) -> None:
    """``trail`` ``(n, 2)`` the path so far (ending at ``rover_xy``), and the velocities in force
    as arrows from ``arrow_z_m`` above the rover: ``nominal`` and ``filtered`` (m/s; None or NaN:
    no arrow), the filtered one orange when ``active`` (the filter changed the nominal)."""
    sink = GeomSink(scene)
    sink.polyline(np.asarray(trail, dtype=np.float64).reshape(-1, 2), TRAIL_Z_M, TRAIL_RGBA, trail_px)
    base = np.array([rover_xy[0], rover_xy[1], arrow_z_m])
    for velocity, rgba in ((nominal, NOMINAL_RGBA), (filtered, ACTIVE_RGBA if active else FILTERED_RGBA)):
        if velocity is None or not np.all(np.isfinite(velocity)) or float(np.hypot(*velocity)) < 1e-6:
            continue
        tip = base + ARROW_SECONDS * np.array([velocity[0], velocity[1], 0.0])
        sink.arrow(base, tip, rgba, ARROW_WIDTH_M)


# --- text ------------------------------------------------------------------------------------------

@lru_cache(maxsize=1)
def _pil() -> SimpleNamespace:
    """Pillow's drawing modules (a dependency of matplotlib and imageio, extra ``sim``), imported
    on first use: the one import of Pillow in this module."""
    from PIL import Image, ImageDraw, ImageFont

    return SimpleNamespace(Image=Image, ImageDraw=ImageDraw, ImageFont=ImageFont)


@lru_cache(maxsize=8)
def font(px: int) -> Any:  # noqa: ANN401 - a PIL font
    return _pil().ImageFont.load_default(size=px)


def _rgb(rgba: tuple[float, ...]) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba[:3])  # type: ignore[return-value]


@dataclass(frozen=True)
class PanelText:
    """One frame's panel: the lines of the left panel (``(text, swatch rgba or None)``), the badge
    (``(text, rgba)`` or None) and the title in the top-right corner."""

    lines: tuple[tuple[str, tuple[float, ...] | None], ...]
    badge: tuple[str, tuple[float, ...]] | None
    title: str


def _darken(frame: NDArray[np.uint8], rows: slice, cols: slice) -> None:
    frame[rows, cols] = (frame[rows, cols] * 0.35).astype(np.uint8)


def draw_panel(frame: NDArray[np.uint8], text: PanelText) -> NDArray[np.uint8]:
    """``frame`` with the panel drawn on it (in place, and returned). Only the two corners the
    text covers go through Pillow, darkened first with numpy: converting and compositing the
    whole 720p frame would cost more than the text."""
    Image, ImageDraw = _pil().Image, _pil().ImageDraw  # noqa: N806 - Pillow's module names

    height, width = frame.shape[:2]
    px = max(8, round(height / 34))
    face = font(px)
    pad, gap = px // 2, max(2, px // 4)
    line_h = px + gap
    rows = len(text.lines) + (1 if text.badge else 0)
    panel_w = min(width, round(px * 17))
    panel_h = min(height, pad * 2 + rows * line_h)
    _darken(frame, slice(0, panel_h), slice(0, panel_w))
    panel = Image.fromarray(frame[:panel_h, :panel_w])
    draw = ImageDraw.Draw(panel)
    y = pad
    for line, swatch in text.lines:
        x = pad
        if swatch is not None:
            draw.rectangle([x, y + px // 4, x + px - 2, y + px - 2], fill=_rgb(swatch))
            x += px + pad
        draw.text((x, y), line, font=face, fill=(240, 236, 228))
        y += line_h
    if text.badge is not None:
        label, rgba = text.badge
        w = int(face.getlength(label)) + 2 * pad
        draw.rectangle([pad, y, pad + w, y + px + gap], fill=_rgb(rgba))
        draw.text((2 * pad, y + gap // 2), label, font=face, fill=(20, 16, 12))
    frame[:panel_h, :panel_w] = np.asarray(panel)
    title_w = min(width - panel_w, int(face.getlength(text.title)) + 2 * pad)
    if title_w > 2 * pad:
        title_h = min(height, line_h + pad)
        _darken(frame, slice(0, title_h), slice(width - title_w, width))
        corner = Image.fromarray(frame[:title_h, width - title_w:])
        ImageDraw.Draw(corner).text((pad, pad // 2), text.title, font=face, fill=(240, 236, 228))
        frame[:title_h, width - title_w:] = np.asarray(corner)
    return frame


# --- the map inset: a cached picture and what moves on it ------------------------------------------

@dataclass(frozen=True)
class PinholeView:
    """A MuJoCo free camera as a pinhole (MuJoCo's conventions, ``mjv_cameraInModel``): where
    world points land in its ``width × height`` picture."""

    position: NDArray[np.float64]
    forward: NDArray[np.float64]
    right: NDArray[np.float64]
    up: NDArray[np.float64]
    focal_px: float
    width: int
    height: int

    @classmethod
    def of_camera(cls, lookat: NDArray[np.float64], distance_m: float, azimuth_deg: float, elevation_deg: float,
                  fovy_deg: float, width: int, height: int) -> PinholeView:
        a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
        forward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
        right = np.cross(forward, up)
        focal = (height / 2) / math.tan(math.radians(fovy_deg) / 2)
        return cls(np.asarray(lookat, dtype=np.float64) - distance_m * forward, forward, right, up, focal, width, height)

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel coordinates ``(n, 2)`` (x right, y down, pixel centres at half-integers) of
        world points ``(n, 3)`` (or ``(n, 2)`` on the ground)."""
        points = np.asarray(points, dtype=np.float64)
        if points.shape[-1] == 2:
            points = np.concatenate([points, np.zeros((*points.shape[:-1], 1))], axis=-1)
        rel = points - self.position
        depth = rel @ self.forward
        u = self.width / 2 + self.focal_px * (rel @ self.right) / depth
        v = self.height / 2 - self.focal_px * (rel @ self.up) / depth
        return np.stack([u, v], axis=-1)


def _arrow_2d(draw: Any, tail: NDArray[np.float64], tip: NDArray[np.float64], rgb: tuple[int, int, int],  # noqa: ANN401
              width: int) -> None:
    length = float(np.hypot(*(tip - tail)))
    if length < 1.0:
        return
    direction = (tip - tail) / length
    normal = np.array([-direction[1], direction[0]])
    head = min(length * 0.4, 3.0 * width + 3)
    base = tip - head * direction
    draw.line([tuple(tail), tuple(base)], fill=rgb, width=width)
    draw.polygon([tuple(tip), tuple(base + 0.6 * head * normal), tuple(base - 0.6 * head * normal)], fill=rgb)


def draw_inset(background: NDArray[np.uint8], view: PinholeView, trail: NDArray[np.float64],
               rover_xy: NDArray[np.float64], yaw_rad: float, footprint_m: tuple[float, float],
               nominal: NDArray[np.float64] | None, filtered: NDArray[np.float64] | None,
               active: bool) -> NDArray[np.uint8]:
    """The map inset of one frame: the cached ``background`` (the world and its static marks,
    rendered once without the rover) with the trail, the rover's footprint (half length, half
    width) and the velocity arrows drawn on it where ``view`` sees them on the ground."""
    Image, ImageDraw = _pil().Image, _pil().ImageDraw  # noqa: N806 - Pillow's module names

    image = Image.fromarray(background)
    draw = ImageDraw.Draw(image)
    width = max(1, round(background.shape[0] / 140))
    if len(trail) > 1:
        draw.line([tuple(p) for p in view.project(trail)], fill=_rgb(TRAIL_RGBA), width=width)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    hl, hw = footprint_m
    corners = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]]) @ np.array([[c, s], [-s, c]]) + rover_xy
    draw.polygon([tuple(p) for p in view.project(corners)], fill=(40, 80, 235), outline=(250, 250, 250))
    tail = view.project(np.asarray(rover_xy)[None, :])[0]
    for velocity, rgba in ((nominal, NOMINAL_RGBA), (filtered, ACTIVE_RGBA if active else FILTERED_RGBA)):
        if velocity is None or not np.all(np.isfinite(velocity)):
            continue
        tip = view.project((np.asarray(rover_xy) + ARROW_SECONDS * np.asarray(velocity))[None, :])[0]
        _arrow_2d(draw, tail, tip, _rgb(rgba), width)
    return np.asarray(image)


def paste_inset(frame: NDArray[np.uint8], inset: NDArray[np.uint8], margin_px: int,
                border_rgb: tuple[int, int, int] = (235, 225, 205)) -> NDArray[np.uint8]:
    """``inset`` in the bottom-right corner of ``frame`` (in place), framed by a 2 px border."""
    h, w = inset.shape[:2]
    height, width = frame.shape[:2]
    y0, x0 = height - margin_px - h, width - margin_px - w
    if y0 < 2 or x0 < 2:
        return frame  # a frame too small for an inset shows the main view only
    frame[y0 - 2:y0 + h + 2, x0 - 2:x0 + w + 2] = border_rgb
    frame[y0:y0 + h, x0:x0 + w] = inset
    return frame
