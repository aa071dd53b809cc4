"""One ``<model>``: its frame graph (SDFormat 1.9 ``relative_to`` / ``attached_to`` semantics),
links with inertia and shapes, joints with axes and limits, and plugins."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from marsnav.sdf.elements import Context, flag, floats, number, pose_element
from marsnav.sdf.frames import Transform
from marsnav.sdf.schema import (
    MODEL_FRAME,
    SUPPORTED_GEOMETRY,
    UNLIMITED,
    WORLD_FRAME,
    Geometry,
    Inertial,
    Joint,
    Link,
    Model,
    Plugin,
    Shape,
)

# --- frame graph ---------------------------------------------------------------------------------

@dataclass
class FrameNode:
    local: Transform
    relative_to: str
    """Name of the frame the local pose is expressed in."""
    ctx: Context
    """Context of the pose element (or of the owner when there is no pose)."""
    element: ET.Element
    pose_element: ET.Element | None


class FrameGraph:
    """Resolve ``relative_to`` chains to poses in the scope's root frame, catching cycles."""

    def __init__(self, root: str, scope: str) -> None:
        self.root = root
        self.scope = scope
        self.nodes: dict[str, FrameNode] = {}
        self._resolved: dict[str, Transform] = {root: Transform.identity()}

    def add(self, name: str, node: FrameNode, owner_ctx: Context) -> None:
        if name in self.nodes or name == self.root:
            raise owner_ctx.error(f"the name '{name}' is used twice in {self.scope} (links, joints "
                                  "and frames share one name scope)", node.element)
        if name in (MODEL_FRAME, WORLD_FRAME) or name.startswith("__"):
            raise owner_ctx.error(f"'{name}' is a reserved frame name", node.element)
        self.nodes[name] = node

    def pose(self, name: str, _stack: tuple[str, ...] = ()) -> Transform:
        if name in self._resolved:
            return self._resolved[name]
        node = self.nodes[name]
        if node.relative_to in _stack or node.relative_to == name:
            cycle = " -> ".join((*_stack, name, node.relative_to))
            raise node.ctx.error(f"relative_to forms a cycle ({cycle})", node.pose_element if node.pose_element is not None else node.element)
        if node.relative_to != self.root and node.relative_to not in self.nodes:
            raise node.ctx.error(f"unknown frame '{node.relative_to}'", node.pose_element if node.pose_element is not None else node.element)
        result = self.pose(node.relative_to, (*_stack, name)) @ node.local
        self._resolved[name] = result
        return result


# --- models ------------------------------------------------------------------------------------

def _geometry(ctx: Context, owner: ET.Element) -> Geometry:
    element = owner.find("geometry")
    if element is None:
        raise ctx.error("missing <geometry>", owner)
    gctx = ctx.child(element)
    shapes = list(element)
    if len(shapes) != 1:
        raise gctx.error(f"expected exactly one shape, got {len(shapes)}", element)
    shape = shapes[0]
    sctx = gctx.child(shape)
    kind = shape.tag
    if kind not in SUPPORTED_GEOMETRY:
        raise sctx.error(f"geometry <{kind}> is not supported (supported: {', '.join(SUPPORTED_GEOMETRY)})", shape)

    def need(tag: str, count: int) -> tuple[float, ...]:
        item = shape.find(tag)
        if item is None:
            raise sctx.error(f"missing <{tag}>", shape)
        values = floats(sctx.child(item), item, count)
        if any(v <= 0 for v in values) and tag != "normal":
            raise sctx.child(item).error(f"must be > 0, got {values}", item)
        return values

    if kind == "box":
        return Geometry("box", need("size", 3))
    if kind == "sphere":
        return Geometry("sphere", need("radius", 1))
    if kind in ("cylinder", "capsule"):
        return Geometry(kind, need("radius", 1) + need("length", 1))
    normal = need("normal", 3) if shape.find("normal") is not None else (0.0, 0.0, 1.0)
    size = need("size", 2) if shape.find("size") is not None else (1.0, 1.0)
    n = np.asarray(normal)
    if np.linalg.norm(n) == 0:
        raise sctx.error("plane <normal> must not be zero", shape)
    unit = n / np.linalg.norm(n)
    return Geometry("plane", size, (float(unit[0]), float(unit[1]), float(unit[2])))


def _rgba(ctx: Context, owner: ET.Element) -> tuple[float, float, float, float] | None:
    material = owner.find("material")
    if material is None:
        return None
    for tag in ("diffuse", "ambient"):
        item = material.find(tag)
        if item is not None:
            values = floats(ctx.child(material).child(item), item, (3, 4))
            return (*values[:3], values[3] if len(values) == 4 else 1.0)  # type: ignore[return-value]
    return None


def _friction(ctx: Context, owner: ET.Element) -> float | None:
    mu = owner.find("surface/friction/ode/mu")
    if mu is None:
        return None
    return floats(ctx.child(mu), mu, 1)[0]


def _inertial(ctx: Context, link: ET.Element) -> Inertial:
    element = link.find("inertial")
    if element is None:  # SDFormat's defaults
        return Inertial(1.0, np.eye(3), Transform.identity())
    ictx = ctx.child(element)
    mass = number(ictx, element, "mass", 1.0)
    if mass <= 0:
        raise ictx.error(f"<mass> must be > 0, got {mass}", element)
    tensor = element.find("inertia")
    values = {"ixx": 1.0, "iyy": 1.0, "izz": 1.0, "ixy": 0.0, "ixz": 0.0, "iyz": 0.0}
    if tensor is not None:
        tctx = ictx.child(tensor)
        values = {key: number(tctx, tensor, key, default) for key, default in values.items()}
    inertia = np.array([[values["ixx"], values["ixy"], values["ixz"]],
                        [values["ixy"], values["iyy"], values["iyz"]],
                        [values["ixz"], values["iyz"], values["izz"]]])
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0 or eig[2] > eig[0] + eig[1] + 1e-9 * eig[2]:
        raise ictx.error(f"<inertia> is not physical (principal moments {eig.tolist()} must be > 0 "
                         "and satisfy the triangle inequality)", element)
    pose, relative_to, pctx, pose_el = pose_element(ictx, element)
    if relative_to is not None:
        raise pctx.error("relative_to is not allowed on an <inertial> pose (it is relative to its link)", pose_el)
    return Inertial(mass, inertia, pose)


def read_plugins(ctx: Context, parent: ET.Element) -> tuple[Plugin, ...]:
    plugins = []
    for element in parent.findall("plugin"):
        pctx = ctx.child(element)
        filename, name = element.get("filename"), element.get("name")
        if not filename or not name:
            raise pctx.error("a <plugin> needs both filename and name attributes", element)
        params: dict[str, list[str]] = {}
        for item in element:
            params.setdefault(item.tag, []).append((item.text or "").strip())
        plugins.append(Plugin(filename, name, {k: tuple(v) for k, v in params.items()},
                              f"{ctx.doc.source}: {pctx.path}"))
    return tuple(plugins)


def _model_frames(ctx: Context, element: ET.Element, model_name: str) -> tuple[FrameGraph, dict[str, str]]:
    """The model's pose graph (links, joints, frames) and what each joint/frame is attached to."""
    graph = FrameGraph(MODEL_FRAME, f"model '{model_name}'")
    attached: dict[str, str] = {}
    for link in element.findall("link"):
        lctx = ctx.child(link)
        if not link.get("name"):
            raise lctx.error("a <link> needs a name", link)
        pose, rel, pctx, pel = pose_element(lctx, link)
        graph.add(link.get("name"), FrameNode(pose, rel or MODEL_FRAME, pctx, link, pel), lctx)
    for joint in element.findall("joint"):
        jctx = ctx.child(joint)
        if not joint.get("name"):
            raise jctx.error("a <joint> needs a name", joint)
        child = joint.find("child")
        if child is None or not (child.text or "").strip():
            raise jctx.error("missing <child>", joint)
        pose, rel, pctx, pel = pose_element(jctx, joint)
        # A joint's frame defaults to its child link's.
        graph.add(joint.get("name"), FrameNode(pose, rel or child.text.strip(), pctx, joint, pel), jctx)
        attached[joint.get("name")] = child.text.strip()
    for frame in element.findall("frame"):
        fctx = ctx.child(frame)
        if not frame.get("name"):
            raise fctx.error("a <frame> needs a name", frame)
        target = frame.get("attached_to") or MODEL_FRAME
        pose, rel, pctx, pel = pose_element(fctx, frame)
        graph.add(frame.get("name"), FrameNode(pose, rel or target, pctx, frame, pel), fctx)
        attached[frame.get("name")] = target
    return graph, attached


def _attached_links(ctx: Context, element: ET.Element, links: list[str], canonical: str | None,
                    attached: dict[str, str]) -> dict[str, str | None]:
    """The link every frame moves with: follow ``attached_to`` (and joints' children) to a link;
    the model frame is attached to the canonical link."""
    owners = {e.get("name"): e for e in (*element.findall("frame"), *element.findall("joint"))}

    def resolve(frame: str, stack: tuple[str, ...] = ()) -> str | None:
        if frame == MODEL_FRAME:
            return canonical
        if frame in links:
            return frame
        if frame in stack:
            raise ctx.error(f"attached_to forms a cycle ({' -> '.join((*stack, frame))})", element)
        if frame not in attached:
            owner = owners[stack[-1]]
            what = "attached_to" if owner.tag == "frame" else "<child>"
            raise ctx.child(owner).error(f"{what} names unknown frame '{frame}'", owner)
        return resolve(attached[frame], (*stack, frame))

    return {n: resolve(n) for n in [*links, *attached, MODEL_FRAME]}


def _model_pose(ctx: Context, element: ET.Element, graph: FrameGraph, world_frames: FrameGraph,
                world_pose_of: dict[str, Transform]) -> Transform:
    """The model frame in the world; with ``placement_frame`` the pose places that frame."""
    pose, rel, pctx, pel = pose_element(ctx, element)
    base = world_pose_of.get(rel) if rel is not None else Transform.identity()
    if rel is not None and base is None:
        if rel in world_frames.nodes or rel == WORLD_FRAME:
            base = world_frames.pose(rel)
        else:
            raise pctx.error(f"unknown frame '{rel}' (a model pose may be relative to the world, a "
                             "world <frame> or a model declared before it)", pel)
    placement = element.get("placement_frame")
    model_in_placement = Transform.identity()
    if placement:
        if placement not in graph.nodes:
            raise ctx.error(f"placement_frame '{placement}' is not a frame of the model", element)
        model_in_placement = graph.pose(placement).inverse()
    return base @ pose @ model_in_placement


def _frame_in(frames: dict[str, Transform], name: str | None, default: str, ctx: Context,
              element: ET.Element) -> Transform:
    """World pose of the frame ``name`` (``default`` when not given), or an error naming it."""
    key = name or default
    if key not in frames:
        raise ctx.error(f"unknown frame '{key}'", element)
    return frames[key]


def _read_link(ctx: Context, link: ET.Element, frames: dict[str, Transform], graph: FrameGraph) -> Link:
    name = link.get("name")
    shapes: dict[str, list[Shape]] = {"collision": [], "visual": []}
    for role in ("collision", "visual"):
        for item in link.findall(role):
            sctx = ctx.child(item)
            spose, srel, spctx, spel = pose_element(sctx, item)
            world = _frame_in(frames, srel, name, spctx, spel if spel is not None else item) @ spose
            shapes[role].append(Shape(
                name=item.get("name") or f"{role}_{len(shapes[role])}", role=role,
                geometry=_geometry(sctx, item), pose_in_link=frames[name].inverse() @ world,
                pose=world, rgba=_rgba(sctx, item) if role == "visual" else None,
                friction=_friction(sctx, item) if role == "collision" else None))
    return Link(name, frames[name], graph.pose(name), _inertial(ctx, link),
                tuple(shapes["collision"]), tuple(shapes["visual"]))


def _read_axis(ctx: Context, joint: ET.Element, jtype: str, frames: dict[str, Transform]
               ) -> tuple[np.ndarray, float, float, float]:
    """World axis, limits and damping of a revolute, continuous or prismatic joint."""
    axis = joint.find("axis")
    if axis is None or axis.find("xyz") is None:
        raise ctx.error(f"a {jtype} joint needs <axis><xyz>", joint)
    actx = ctx.child(axis)
    xyz_el = axis.find("xyz")
    xctx = actx.child(xyz_el, "expressed_in")
    xyz = np.asarray(floats(xctx, xyz_el, 3))
    if np.linalg.norm(xyz) == 0:
        raise xctx.error("the axis must not be zero", xyz_el)
    frame = _frame_in(frames, xyz_el.get("expressed_in"), joint.get("name"), xctx, xyz_el)
    lower, upper, damping = -UNLIMITED, UNLIMITED, 0.0
    limit = axis.find("limit")
    if limit is not None and jtype != "continuous":
        lim_ctx = actx.child(limit)
        lower = number(lim_ctx, limit, "lower", -UNLIMITED)
        upper = number(lim_ctx, limit, "upper", UNLIMITED)
        if lower > upper:
            raise lim_ctx.error(f"<lower> {lower} exceeds <upper> {upper}", limit)
    dynamics = axis.find("dynamics")
    if dynamics is not None:
        damping = number(actx.child(dynamics), dynamics, "damping", 0.0)
    return (frame.rotation @ (xyz / np.linalg.norm(xyz)),
            -math.inf if lower <= -UNLIMITED else lower, math.inf if upper >= UNLIMITED else upper, damping)


def _read_joint(ctx: Context, joint: ET.Element, frames: dict[str, Transform],
                frame_link: dict[str, str | None], attached: dict[str, str], links: dict[str, Link]) -> Joint:
    name, jtype = joint.get("name"), joint.get("type")
    if jtype not in ("revolute", "continuous", "prismatic", "ball", "fixed"):
        raise ctx.error(f"joint type {jtype!r} is not supported (revolute, continuous, "
                        "prismatic, ball, fixed)", joint)
    parent_el = joint.find("parent")
    if parent_el is None or not (parent_el.text or "").strip():
        raise ctx.error("missing <parent>", joint)
    parent = parent_el.text.strip()
    if parent != WORLD_FRAME:
        if parent not in frame_link:
            raise ctx.child(parent_el).error(f"unknown frame '{parent}'", parent_el)
        parent = frame_link[parent]
    child = frame_link[name]
    if child is None or child not in links:
        raise ctx.error(f"<child> must be a link of the model, got '{attached[name]}'", joint)
    if parent == child:
        raise ctx.error(f"parent and child are the same link '{child}'", joint)
    if jtype in ("revolute", "continuous", "prismatic"):
        axis, lower, upper, damping = _read_axis(ctx, joint, jtype, frames)
        return Joint(name, jtype, parent, child, frames[name], axis, lower, upper, damping)
    return Joint(name, jtype, parent, child, frames[name], None)


def read_model(ctx: Context, element: ET.Element, world_frames: FrameGraph,
               world_pose_of: dict[str, Transform]) -> Model:
    """One top-level ``<model>``; ``world_pose_of`` holds the models read before it."""
    name = element.get("name")
    if not name:
        raise ctx.error("a <model> needs a name", element)
    for tag in ("model", "include"):
        nested = element.find(tag)
        if nested is not None:
            raise ctx.child(nested).error(f"<{tag}> inside a model is not supported by this reader "
                                          "(write the links into the model)", nested)
    graph, attached = _model_frames(ctx, element, name)
    link_names = [link.get("name") for link in element.findall("link")]
    canonical = element.get("canonical_link") or (link_names[0] if link_names else None)
    if canonical is not None and canonical not in link_names:
        raise ctx.error(f"canonical_link '{canonical}' is not a link of the model "
                        f"(links: {', '.join(link_names) or 'none'})", element)
    frame_link = _attached_links(ctx, element, link_names, canonical, attached)
    model_pose = _model_pose(ctx, element, graph, world_frames, world_pose_of)
    frames = {MODEL_FRAME: model_pose, **{f: model_pose @ graph.pose(f) for f in graph.nodes}}
    links = {link.get("name"): _read_link(ctx.child(link), link, frames, graph)
             for link in element.findall("link")}
    joints = {joint.get("name"): _read_joint(ctx.child(joint), joint, frames, frame_link, attached, links)
              for joint in element.findall("joint")}
    return Model(name=name, static=flag(ctx, element, "static", False), pose=model_pose,
                 canonical_link=canonical, links=links, joints=joints, frames=frames,
                 frame_attached_link=frame_link, plugins=read_plugins(ctx, element))
