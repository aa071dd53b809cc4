"""An SDFormat 1.9 reader for the worlds this project writes (and hand-edited variants of them).

It reads what a physics engine needs — models, links, geometry, inertia, joints, plugin
parameters — and resolves every pose to the world frame following the SDFormat 1.7+ frame
semantics:

* a ``<pose relative_to='F'>`` is expressed in frame ``F``; without ``relative_to`` a link's pose
  is relative to the model frame ``__model__``, a joint's to its child link, a ``<frame>``'s to
  the frame it is ``attached_to`` (the model frame if that is empty), a collision's or visual's
  to its link, and a top-level model's to the world;
* ``<frame name attached_to>`` declares named frames; links, joints and frames share one name
  scope per model; ``__model__`` is the model frame, which is attached to the canonical link
  (``canonical_link`` attribute, else the first link); ``placement_frame`` is honoured;
* ``<axis><xyz expressed_in='F'>`` (default: the joint frame).

Anything the reader cannot represent faithfully (``<include>``, nested models, meshes) is an
error, not a silent approximation. Every error names the file and the offending element, e.g.
``world.sdf: <model name='rover_blue'>/<link name='chassis'>/<pose relative_to='nope'>: unknown
frame 'nope' (line 12)``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from marsnav.sdf.elements import Context, Document, floats, number, pose_element
from marsnav.sdf.frames import Transform
from marsnav.sdf.model_reader import FrameGraph, FrameNode, read_model, read_plugins
from marsnav.sdf.schema import WORLD_FRAME, Geometry, Link, Model, SdfError, Shape, World

# The types a world is made of live in marsnav.sdf.schema (model_reader builds them); the reader
# re-exports those its callers name, so that reading a world takes one import.
__all__ = ["Geometry", "Link", "Model", "SdfError", "Shape", "World", "parse_world", "read_world"]


# --- entry points --------------------------------------------------------------------------------

def parse_world(text: str, source: str = "<string>") -> World:
    """Parse SDFormat text holding one ``<world>``; ``source`` names it in errors."""
    doc = Document(text, source)
    root = doc.root
    ctx = Context(doc)
    if root.tag != "sdf":
        raise SdfError(f"{source}: the root element is <{root.tag}>, expected <sdf>")
    version = root.get("version")
    try:
        major, minor = (int(p) for p in (version or "").split(".")[:2])
    except ValueError:
        raise SdfError(f"{source}: <sdf> needs a version attribute like '1.9', got {version!r}") from None
    if (major, minor) < (1, 7):
        raise SdfError(f"{source}: SDFormat {version} predates the frame semantics this reader "
                       "implements; convert it with `gz sdf -p` (1.7 or later)")
    worlds = root.findall("world")
    if len(worlds) != 1:
        raise SdfError(f"{source}: expected exactly one <world>, found {len(worlds)}")
    world = worlds[0]
    wctx = ctx.child(world)
    include = world.find("include")
    if include is not None:
        raise wctx.child(include).error("<include> is not supported by this reader (it would need "
                                        "the model's URI resolved); write the model inline", include)
    gravity_el = world.find("gravity")
    gravity = np.array([0.0, 0.0, -9.8]) if gravity_el is None else np.array(
        floats(wctx.child(gravity_el), gravity_el, 3))
    max_step = 0.001
    physics = world.find("physics")
    if physics is not None:
        max_step = number(wctx.child(physics), physics, "max_step_size", 0.001)
        if max_step <= 0:
            raise wctx.child(physics).error(f"<max_step_size> must be > 0, got {max_step}", physics)

    world_frames = FrameGraph(WORLD_FRAME, "the world")
    for frame in world.findall("frame"):
        fctx = wctx.child(frame)
        pose, rel, pctx, pel = pose_element(fctx, frame)
        target = frame.get("attached_to") or WORLD_FRAME
        if not frame.get("name"):
            raise fctx.error("a <frame> needs a name", frame)
        world_frames.add(frame.get("name"), FrameNode(pose, rel or target, pctx, frame, pel), fctx)
    models: dict[str, Model] = {}
    model_poses: dict[str, Transform] = {}
    for element in world.findall("model"):
        mctx = ctx.child(element)  # model paths start at the model: shorter, still unique
        model = read_model(mctx, element, world_frames, model_poses)
        if model.name in models:
            raise mctx.error(f"two models are named '{model.name}'", element)
        models[model.name] = model
        model_poses[model.name] = model.pose
    frames = {name: world_frames.pose(name) for name in world_frames.nodes}
    return World(name=world.get("name") or "default", source=source, gravity=gravity,
                 max_step_size_s=max_step, models=models, plugins=read_plugins(wctx, world), frames=frames)


def read_world(path: str | os.PathLike[str]) -> World:
    """Read a world file; errors name the file (by its name as given) and the element."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"world file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise SdfError(f"{path}: not UTF-8 text ({error})") from None
    return parse_world(text, str(path))
