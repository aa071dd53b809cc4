"""The Mars look of the films: the physics' own MJCF (:func:`marsnav.sim.mjcf.build_mjcf`, the
model the SDF world describes) dressed for the camera, as a second model used only to render.

Only what the renderer reads changes: a generated regolith texture on the ground (which also
lets the chase camera's viewer see the rover move; the film's static marks are painted into it,
:func:`marsnav.sim.overlay.paint_marks`), a rock texture on the boulders and a warm sun. Bodies,
joints, inertias and collision shapes are the physics' exactly, so the model takes the physics'
``qpos`` as it is (:func:`marsnav.sim.filmmaker.schedule_of` checks the joints match); the physics
never sees this model, so nothing here can change a contact or a trajectory.

The sky is a gradient skybox, butterscotch above the horizon and dusky ground below it, which
the camera sees past the map's edge, so the map does not end in a void. (Painting the frame's
background pixels instead, measured, costs as much: 8 ms of CPU a 720p frame either way.)

Shadows are drawn, not shadow-mapped: the boulders' are painted into the ground's texture
and the rover's is a translucent ellipse that follows it, both cast along the sun's direction
here (:data:`SUN_DIR`). Measured under software GL (OSMesa and EGL both run Mesa's llvmpipe here), the
light's ``castshadow`` costs 20 ms of CPU more per 720p frame (MuJoCo draws the lit scene a
second time) and covers the ground and the rover with shadow acne at every shadow-map size and
sun angle tried (512 to 4096 texels, the sun 55° to 75° high).
"""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

SKY = "0.86 0.66 0.50"
"""The Martian daytime sky: butterscotch (suspended dust)."""
FAR_GROUND = "0.50 0.28 0.17"
"""The skybox below the horizon: the map's regolith darkened by distance."""
SUN_DIR = (-0.45, 0.35, -0.82)
"""The sun's direction: about 55° high, from the south-east, so the shadows fall a little longer
than the boulders are tall, which shows their height."""
SUN_DIFFUSE = "0.85 0.74 0.62"
SUN_AMBIENT = "0.38 0.31 0.26"
HEADLIGHT = ("0.10 0.09 0.08", "0.22 0.20 0.18")
"""The camera's own light (ambient, diffuse), kept weak: the sun does the shading."""
GROUND_TEXTURE_MAX_PX = 2048
"""The ground's texture spans the map once, at most this many texels a side: 1.2 cm a texel on
the 25 m map, finer than a pixel of the chase camera's near ground (12 MB, uploaded once)."""
GROUND_TILE_M = 12.5
"""The regolith's noise repeats every 12.5 m (twice across the shipped map, where a 6 m tile showed
its repetition from above)."""
GROUND_TEXTURE = "film_ground"
TEXTURE_SEED = 2026
"""The textures are generated from a fixed seed: every film of a world looks the same."""


def fractal_noise(size: int, octaves: int = 5, seed: int = TEXTURE_SEED) -> NDArray[np.float64]:
    """Tileable value noise ``(size, size)`` in [0, 1]: octaves of smoothly interpolated random
    grids (4, 8, 16... cells), each half as strong as the last."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size, size))
    weight, total = 1.0, 0.0
    coords = np.arange(size) / size
    for octave in range(octaves):
        cells = 4 * 2 ** octave
        grid = rng.random((cells, cells))
        x = coords * cells
        i = np.floor(x).astype(int)
        f = x - i
        f = f * f * (3 - 2 * f)  # smoothstep: no grid lines
        i0, i1 = i % cells, (i + 1) % cells  # wraps: the texture tiles seamlessly
        rows0 = grid[i0][:, i0] * (1 - f)[None, :] + grid[i0][:, i1] * f[None, :]
        rows1 = grid[i1][:, i0] * (1 - f)[None, :] + grid[i1][:, i1] * f[None, :]
        out += weight * (rows0 * (1 - f)[:, None] + rows1 * f[:, None])
        total += weight
        weight *= 0.5
    out /= total
    return (out - out.min()) / max(out.max() - out.min(), 1e-12)


def _png(grey: NDArray[np.float64]) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.repeat((np.clip(grey, 0, 1) * 255).astype(np.uint8)[:, :, None], 3, axis=2)).save(
        buffer, format="PNG")
    return buffer.getvalue()


def regolith(width_px: int, height_px: int, texel_m: float) -> NDArray[np.float64]:
    """Grey regolith ``(height, width)`` in [0, 1] at ``texel_m`` a texel: rolling brightness,
    finer mottling and a sprinkle of dark pebbles, in a tile of :data:`GROUND_TILE_M` repeated."""
    tile = int(np.clip(round(GROUND_TILE_M / texel_m), 16, max(width_px, height_px)))
    broad = fractal_noise(tile, 5, TEXTURE_SEED)
    fine = fractal_noise(tile, 3, TEXTURE_SEED + 1)
    shade = 0.74 + 0.34 * broad + 0.12 * (fine - 0.5)
    pebbles = np.random.default_rng(TEXTURE_SEED + 2).random((tile, tile)) > 0.997
    shade[pebbles] *= 0.6
    shade /= shade.max()
    reps = (-(-height_px // tile), -(-width_px // tile))
    return np.tile(shade, reps)[:height_px, :width_px]


@dataclass(frozen=True)
class GroundPlane:
    """The map's ground plane in the render model: its texture's name and size (texels), the
    plane's ``bounds`` ``(x0, y0, x1, y1)`` (m) and its SDF colour (which the texture carries)."""

    texture: str
    width_px: int
    height_px: int
    bounds: tuple[float, float, float, float]
    rgb: tuple[float, float, float]


def rock_texture(size: int = 256) -> bytes:
    """A grey rock PNG for the boulders (their SDF colour tints it)."""
    return _png(0.6 + 0.45 * fractal_noise(size, 6, TEXTURE_SEED + 3))


def _largest_plane(worldbody: ET.Element) -> ET.Element | None:
    best, area = None, -1.0
    for geom in worldbody.iter("geom"):
        if geom.get("type") == "plane" and geom.get("group") == "0":
            sx, sy = (float(v) for v in geom.get("size", "1 1 1").split()[:2])
            if sx * sy > area:
                best, area = geom, sx * sy
    return best


def _moving_geoms(worldbody: ET.Element) -> set[ET.Element]:
    """The geoms of bodies that move (under a joint): the rover keeps its SDF colours."""
    out: set[ET.Element] = set()

    def visit(node: ET.Element, moving: bool) -> None:
        for child in node:
            if child.tag == "body":
                visit(child, moving or child.find("freejoint") is not None or child.find("joint") is not None)
            elif child.tag == "geom" and moving:
                out.add(child)

    visit(worldbody, False)
    return out


def film_mjcf(xml: str, size: tuple[int, int]) -> tuple[str, dict[str, bytes], GroundPlane | None]:
    """The render-only MJCF of the physics MJCF ``xml`` (module docstring) for frames up to
    ``size`` pixels, the texture files it names (``MjModel.from_xml_string(xml, assets)``), and
    its ground plane, whose texture is a placeholder of the right size until
    :func:`set_ground` fills it (None: the world has no ground plane)."""
    root = ET.fromstring(xml)
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    for child in list(visual):
        visual.remove(child)
    width, height = size
    ET.SubElement(visual, "global", offwidth=str(width), offheight=str(height))
    # offsamples 0: software GL spends most of a frame resolving multisampling (render.py).
    ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")
    ET.SubElement(visual, "headlight", ambient=HEADLIGHT[0], diffuse=HEADLIGHT[1], specular="0 0 0")

    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="film_sky", type="skybox", builtin="gradient",
                  rgb1=SKY, rgb2=FAR_GROUND, width="64", height="384")
    ET.SubElement(asset, "texture", name="film_rock", type="cube", file="film_rock.png")
    ET.SubElement(asset, "material", name="film_rock", texture="film_rock", texrepeat="2 2",
                  specular="0.08", shininess="0.1")
    ET.SubElement(asset, "material", name="film_pad", emission="0.35", specular="0")

    worldbody = root.find("worldbody")
    if worldbody is None:
        raise ValueError("the MJCF has no <worldbody>")
    for light in worldbody.iter("light"):
        light.set("castshadow", "false")  # drawn shadows instead (module docstring)
        light.set("dir", " ".join(repr(v) for v in SUN_DIR))
        light.set("diffuse", SUN_DIFFUSE)
        light.set("ambient", SUN_AMBIENT)
        light.set("specular", "0.1 0.1 0.1")
    ground = _largest_plane(worldbody)
    plane = None
    if ground is not None:
        plane = _ground_plane(ground, worldbody)
        # The texture spans the plane once (texuniform false, one repeat); its texels come later.
        ET.SubElement(asset, "texture", name=GROUND_TEXTURE, type="2d", builtin="flat", rgb1="1 1 1",
                      width=str(plane.width_px), height=str(plane.height_px))
        ET.SubElement(asset, "material", name=GROUND_TEXTURE, texture=GROUND_TEXTURE, texrepeat="1 1",
                      texuniform="false", specular="0.03", shininess="0.05", reflectance="0")
    rover = _moving_geoms(worldbody)
    for geom in worldbody.iter("geom"):
        if geom.get("group") != "0" or geom in rover:
            continue  # collision shapes (hidden), tyres and the rover keep what they had
        if geom is ground:
            geom.set("material", GROUND_TEXTURE)
            geom.set("rgba", "1 1 1 1")  # its colour is in the texture
        elif geom.get("type") == "plane":
            geom.set("material", "film_pad")  # the target: a flat, slightly glowing pad
        else:
            geom.set("material", "film_rock")
    return ET.tostring(root, encoding="unicode"), {"film_rock.png": rock_texture()}, plane


def _ground_plane(geom: ET.Element, worldbody: ET.Element) -> GroundPlane:
    """The :class:`GroundPlane` of the ground's plane geom (an axis-aligned plane facing up in a
    body of the world: the ground the world check accepts)."""
    parents = {child: parent for parent in worldbody.iter() for child in parent}
    centre = np.zeros(3)
    node = geom
    while node is not None and node is not worldbody:
        centre += np.array([float(v) for v in node.get("pos", "0 0 0").split()])
        node = parents.get(node)
    sx, sy = (float(v) for v in geom.get("size", "1 1 1").split()[:2])
    texel = 2 * max(sx, sy) / GROUND_TEXTURE_MAX_PX
    rgba = [float(v) for v in geom.get("rgba", "0.78 0.42 0.24 1").split()]
    return GroundPlane(GROUND_TEXTURE, max(16, math.ceil(2 * sx / texel)), max(16, math.ceil(2 * sy / texel)),
                       (centre[0] - sx, centre[1] - sy, centre[0] + sx, centre[1] + sy), (rgba[0], rgba[1], rgba[2]))


def ground_texels(plane: GroundPlane, paint=None) -> NDArray[np.uint8]:  # noqa: ANN001 - a callable
    """The ground's texels ``(height, width, 3)``: the regolith in the plane's colour, then
    ``paint(rgb, bounds)`` (the film's static marks) over it."""
    x0, _, x1, _ = plane.bounds
    grey = regolith(plane.width_px, plane.height_px, (x1 - x0) / plane.width_px).astype(np.float32)
    rgb = grey[..., None] * np.asarray(plane.rgb, dtype=np.float32)
    if paint is not None:
        paint(rgb, plane.bounds)
    return (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8)


def set_ground(model, plane: GroundPlane, texels: NDArray[np.uint8]) -> None:  # noqa: ANN001 - a mujoco.MjModel
    """Put ``texels`` into the model's ground texture (before any renderer uploads it)."""
    import mujoco

    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, plane.texture)
    if index < 0 or texels.shape != (plane.height_px, plane.width_px, 3) or model.tex_nchannel[index] != 3:
        raise ValueError(f"the ground texture {plane.texture!r} does not take texels of shape {texels.shape}")
    adr = int(model.tex_adr[index])
    model.tex_data[adr:adr + texels.size] = texels.ravel()
