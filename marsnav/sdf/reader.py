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

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import numpy as np
from numpy.typing import NDArray

from marsnav.sdf.frames import Transform, rotation_quat, rotation_rpy

MODEL_FRAME = "__model__"
WORLD_FRAME = "world"
UNLIMITED = 1e16
"""SDFormat's default joint limit magnitude: a limit at least this large means "no limit"."""

SUPPORTED_GEOMETRY = ("box", "cylinder", "sphere", "plane", "capsule")


class SdfError(ValueError):
    """A world file that cannot be read; the message names the file and the element."""


# --- the parsed world ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Geometry:
    """One shape: ``kind`` is one of :data:`SUPPORTED_GEOMETRY`.

    ``size`` (m): box ``(sx, sy, sz)`` full lengths; cylinder and capsule ``(radius, length)``;
    sphere ``(radius,)``; plane ``(sx, sy)`` with ``normal`` (3,) (planes collide as infinite).
    """

    kind: str
    size: tuple[float, ...]
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Shape:
    """A ``<collision>`` or ``<visual>`` of a link."""

    name: str
    role: str
    """``"collision"`` or ``"visual"``."""
    geometry: Geometry
    pose_in_link: Transform
    pose: Transform
    """World pose at the file's initial state."""
    rgba: tuple[float, float, float, float] | None = None
    friction: float | None = None
    """``<surface><friction><ode><mu>`` when given."""


@dataclass(frozen=True)
class Inertial:
    """Mass (kg) and inertia (kg·m², (3, 3), about the centre of mass in ``pose_in_link``)."""

    mass: float
    inertia: NDArray[np.float64]
    pose_in_link: Transform


@dataclass(frozen=True)
class Link:
    name: str
    pose: Transform
    """World pose of the link frame."""
    pose_in_model: Transform
    inertial: Inertial
    collisions: tuple[Shape, ...]
    visuals: tuple[Shape, ...]


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    """``revolute``, ``continuous``, ``prismatic``, ``ball`` or ``fixed``."""
    parent: str
    """Parent link name, or ``"world"``."""
    child: str
    """Child link name."""
    pose: Transform
    """World pose of the joint frame."""
    axis: NDArray[np.float64] | None
    """Unit axis in world coordinates (revolute, continuous, prismatic), else ``None``."""
    lower: float = -math.inf
    upper: float = math.inf
    damping: float = 0.0


@dataclass(frozen=True)
class Plugin:
    """A ``<plugin filename name>`` with its parameter elements (text, in document order)."""

    filename: str
    name: str
    params: dict[str, tuple[str, ...]]
    where: str
    """``file: <model name='…'>/<plugin name='…'>`` for error messages."""

    def has(self, key: str) -> bool:
        return key in self.params

    def text(self, key: str, default: str | None = None) -> str:
        values = self.params.get(key)
        if not values:
            if default is None:
                raise SdfError(f"{self.where}: missing parameter <{key}>")
            return default
        if len(values) > 1:
            raise SdfError(f"{self.where}/<{key}>: given {len(values)} times, expected once")
        return values[0]

    def texts(self, key: str) -> tuple[str, ...]:
        """Every value of a repeatable parameter (e.g. DiffDrive's ``<left_joint>``)."""
        return self.params.get(key, ())

    def number(self, key: str, default: float | None = None) -> float:
        if key not in self.params and default is not None:
            return default
        text = self.text(key)
        try:
            value = float(text)
        except ValueError:
            raise SdfError(f"{self.where}/<{key}>: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise SdfError(f"{self.where}/<{key}>: expected a finite number, got {text!r}")
        return value

    def flag(self, key: str, default: bool) -> bool:
        if key not in self.params:
            return default
        text = self.text(key).strip().lower()
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise SdfError(f"{self.where}/<{key}>: expected true or false, got {text!r}")


@dataclass(frozen=True)
class Model:
    name: str
    static: bool
    pose: Transform
    """World pose of the model frame ``__model__``."""
    canonical_link: str | None
    links: dict[str, Link]
    joints: dict[str, Joint]
    frames: dict[str, Transform]
    """World pose of every named frame of the model: links, joints, ``<frame>``s, ``__model__``."""
    frame_attached_link: dict[str, str | None]
    """Link every frame is (eventually) attached to (``None`` for a model without links)."""
    plugins: tuple[Plugin, ...]

    def plugin(self, suffix: str) -> Plugin | None:
        """The plugin whose ``name`` ends with ``suffix`` (e.g. ``"DiffDrive"``), if any."""
        found = [p for p in self.plugins if p.name.split("::")[-1] == suffix]
        if len(found) > 1:
            raise SdfError(f"{found[1].where}: model '{self.name}' has {len(found)} {suffix} plugins")
        return found[0] if found else None


@dataclass(frozen=True)
class World:
    name: str
    source: str
    gravity: NDArray[np.float64]
    """m/s², world frame, shape (3,)."""
    max_step_size_s: float
    models: dict[str, Model]
    plugins: tuple[Plugin, ...]
    frames: dict[str, Transform] = field(default_factory=dict)


# --- XML with line numbers ----------------------------------------------------------------------

class _Document:
    """The element tree plus the line every element starts on (xml.etree does not keep it)."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self._lines: dict[int, int] = {}
        parser = expat.ParserCreate()
        builder = ET.TreeBuilder()

        def start(tag: str, attrs: dict[str, str]) -> None:
            element = builder.start(tag, attrs)
            self._lines[id(element)] = parser.CurrentLineNumber

        parser.StartElementHandler = start
        parser.EndElementHandler = builder.end
        parser.CharacterDataHandler = builder.data
        try:
            parser.Parse(text, True)
        except expat.ExpatError as error:
            raise SdfError(f"{source}:{error.lineno}: not well-formed XML: "
                           f"{expat.ErrorString(error.code)} (line {error.lineno}, column {error.offset})") from None
        self.root = builder.close()

    def line(self, element: ET.Element) -> int | None:
        return self._lines.get(id(element))


def _label(element: ET.Element, attribute: str | None = None) -> str:
    """``<link name='chassis'>`` (or ``<pose relative_to='x'>`` with ``attribute``)."""
    if attribute is None:
        attribute = "name" if "name" in element.attrib else None
    if attribute is not None and attribute in element.attrib:
        return f"<{element.tag} {attribute}='{element.attrib[attribute]}'>"
    return f"<{element.tag}>"


class _Context:
    """Where we are in the document: builds the error messages."""

    def __init__(self, doc: _Document, path: str = "") -> None:
        self.doc = doc
        self.path = path

    def child(self, element: ET.Element, attribute: str | None = None) -> _Context:
        label = _label(element, attribute)
        return _Context(self.doc, f"{self.path}/{label}" if self.path else label)

    def error(self, message: str, element: ET.Element | None = None) -> SdfError:
        line = self.doc.line(element) if element is not None else None
        suffix = f" (line {line})" if line is not None else ""
        return SdfError(f"{self.doc.source}: {self.path}: {message}{suffix}")


def _floats(ctx: _Context, element: ET.Element, count: int | tuple[int, ...]) -> tuple[float, ...]:
    counts = (count,) if isinstance(count, int) else count
    want = "a number" if counts == (1,) else f"{' or '.join(map(str, counts))} numbers"
    text = (element.text or "").split()
    try:
        values = tuple(float(t) for t in text)
    except ValueError:
        raise ctx.error(f"expected {want}, got {(element.text or '').strip()!r}", element) from None
    if len(values) not in counts:
        raise ctx.error(f"expected {want}, got {len(values)}: {(element.text or '').strip()!r}", element)
    if not all(math.isfinite(v) for v in values):
        raise ctx.error(f"expected finite numbers, got {(element.text or '').strip()!r}", element)
    return values


def _number(ctx: _Context, parent: ET.Element, tag: str, default: float) -> float:
    element = parent.find(tag)
    if element is None:
        return default
    return _floats(ctx.child(element), element, 1)[0]


def _flag(ctx: _Context, parent: ET.Element, tag: str, default: bool) -> bool:
    element = parent.find(tag)
    if element is None:
        return default
    text = (element.text or "").strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ctx.child(element).error(f"expected true or false, got {text!r}", element)


def _pose_element(ctx: _Context, parent: ET.Element) -> tuple[Transform, str | None, _Context, ET.Element | None]:
    """The local pose of ``parent``, its ``relative_to`` (or None) and the pose's context."""
    element = parent.find("pose")
    if element is None:
        return Transform.identity(), None, ctx, None
    pctx = ctx.child(element, "relative_to")
    if not (element.text or "").strip():
        transform = Transform.identity()
    elif element.get("rotation_format", "euler_rpy") == "quat_xyzw":
        x, y, z, qx, qy, qz, qw = _floats(pctx, element, 7)
        try:
            transform = Transform(rotation_quat(qx, qy, qz, qw), np.array([x, y, z]))
        except ValueError as error:
            raise pctx.error(str(error), element) from None
    elif element.get("rotation_format", "euler_rpy") == "euler_rpy":
        x, y, z, roll, pitch, yaw = _floats(pctx, element, 6)
        if element.get("degrees", "false").lower() == "true":
            roll, pitch, yaw = (math.radians(a) for a in (roll, pitch, yaw))
        transform = Transform(rotation_rpy(roll, pitch, yaw), np.array([x, y, z]))
    else:
        raise pctx.error(f"unknown rotation_format {element.get('rotation_format')!r} "
                         "(expected euler_rpy or quat_xyzw)", element)
    relative_to = element.get("relative_to")
    return transform, (relative_to or None), pctx, element


# --- frame graph ---------------------------------------------------------------------------------

@dataclass
class _FrameNode:
    local: Transform
    relative_to: str
    """Name of the frame the local pose is expressed in."""
    ctx: _Context
    """Context of the pose element (or of the owner when there is no pose)."""
    element: ET.Element
    pose_element: ET.Element | None


class _FrameGraph:
    """Resolve ``relative_to`` chains to poses in the scope's root frame, catching cycles."""

    def __init__(self, root: str, scope: str) -> None:
        self.root = root
        self.scope = scope
        self.nodes: dict[str, _FrameNode] = {}
        self._resolved: dict[str, Transform] = {root: Transform.identity()}

    def add(self, name: str, node: _FrameNode, owner_ctx: _Context) -> None:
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

def _geometry(ctx: _Context, owner: ET.Element) -> Geometry:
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
        values = _floats(sctx.child(item), item, count)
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


def _rgba(ctx: _Context, owner: ET.Element) -> tuple[float, float, float, float] | None:
    material = owner.find("material")
    if material is None:
        return None
    for tag in ("diffuse", "ambient"):
        item = material.find(tag)
        if item is not None:
            values = _floats(ctx.child(material).child(item), item, (3, 4))
            return (*values[:3], values[3] if len(values) == 4 else 1.0)  # type: ignore[return-value]
    return None


def _friction(ctx: _Context, owner: ET.Element) -> float | None:
    mu = owner.find("surface/friction/ode/mu")
    if mu is None:
        return None
    return _floats(ctx.child(mu), mu, 1)[0]


def _inertial(ctx: _Context, link: ET.Element) -> Inertial:
    element = link.find("inertial")
    if element is None:  # SDFormat's defaults
        return Inertial(1.0, np.eye(3), Transform.identity())
    ictx = ctx.child(element)
    mass = _number(ictx, element, "mass", 1.0)
    if mass <= 0:
        raise ictx.error(f"<mass> must be > 0, got {mass}", element)
    tensor = element.find("inertia")
    values = {"ixx": 1.0, "iyy": 1.0, "izz": 1.0, "ixy": 0.0, "ixz": 0.0, "iyz": 0.0}
    if tensor is not None:
        tctx = ictx.child(tensor)
        values = {key: _number(tctx, tensor, key, default) for key, default in values.items()}
    inertia = np.array([[values["ixx"], values["ixy"], values["ixz"]],
                        [values["ixy"], values["iyy"], values["iyz"]],
                        [values["ixz"], values["iyz"], values["izz"]]])
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0 or eig[2] > eig[0] + eig[1] + 1e-9 * eig[2]:
        raise ictx.error(f"<inertia> is not physical (principal moments {eig.tolist()} must be > 0 "
                         "and satisfy the triangle inequality)", element)
    pose, relative_to, pctx, pose_el = _pose_element(ictx, element)
    if relative_to is not None:
        raise pctx.error("relative_to is not allowed on an <inertial> pose (it is relative to its link)", pose_el)
    return Inertial(mass, inertia, pose)


def _plugins(ctx: _Context, parent: ET.Element) -> tuple[Plugin, ...]:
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


def _read_model(ctx: _Context, element: ET.Element, world_frames: _FrameGraph,
                world_pose_of: dict[str, Transform]) -> Model:
    name = element.get("name")
    if not name:
        raise ctx.error("a <model> needs a name", element)
    for tag in ("model", "include"):
        nested = element.find(tag)
        if nested is not None:
            raise ctx.child(nested).error(f"<{tag}> inside a model is not supported by this reader "
                                          "(write the links into the model)", nested)
    static = _flag(ctx, element, "static", False)
    graph = _FrameGraph(MODEL_FRAME, f"model '{name}'")
    link_elements = element.findall("link")
    joint_elements = element.findall("joint")
    frame_elements = element.findall("frame")
    attached: dict[str, str] = {}
    for link in link_elements:
        lctx = ctx.child(link)
        if not link.get("name"):
            raise lctx.error("a <link> needs a name", link)
        pose, rel, pctx, pel = _pose_element(lctx, link)
        graph.add(link.get("name"), _FrameNode(pose, rel or MODEL_FRAME, pctx, link, pel), lctx)
    for joint in joint_elements:
        jctx = ctx.child(joint)
        jname = joint.get("name")
        if not jname:
            raise jctx.error("a <joint> needs a name", joint)
        child = joint.find("child")
        if child is None or not (child.text or "").strip():
            raise jctx.error("missing <child>", joint)
        pose, rel, pctx, pel = _pose_element(jctx, joint)
        child_name = child.text.strip()
        graph.add(jname, _FrameNode(pose, rel or child_name, pctx, joint, pel), jctx)
        attached[jname] = child_name
    for frame in frame_elements:
        fctx = ctx.child(frame)
        fname = frame.get("name")
        if not fname:
            raise fctx.error("a <frame> needs a name", frame)
        target = frame.get("attached_to") or MODEL_FRAME
        pose, rel, pctx, pel = _pose_element(fctx, frame)
        graph.add(fname, _FrameNode(pose, rel or target, pctx, frame, pel), fctx)
        attached[fname] = target

    links = [l.get("name") for l in link_elements]
    canonical = element.get("canonical_link") or (links[0] if links else None)
    if canonical is not None and canonical not in links:
        raise ctx.error(f"canonical_link '{canonical}' is not a link of the model "
                        f"(links: {', '.join(links) or 'none'})", element)

    def attached_link(frame: str, stack: tuple[str, ...] = ()) -> str | None:
        if frame == MODEL_FRAME:
            return canonical
        if frame in links:
            return frame
        if frame in stack:
            raise ctx.error(f"attached_to forms a cycle ({' -> '.join((*stack, frame))})", element)
        if frame not in attached:
            owner = next(e for e in frame_elements + joint_elements if e.get("name") == stack[-1])
            what = "attached_to" if owner.tag == "frame" else "<child>"
            raise ctx.child(owner).error(f"{what} names unknown frame '{frame}'", owner)
        return attached_link(attached[frame], (*stack, frame))

    frame_link = {n: attached_link(n) for n in [*links, *attached, MODEL_FRAME]}

    # The model frame in the world (with placement_frame: the pose places that frame instead).
    pose, rel, pctx, pel = _pose_element(ctx, element)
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
    model_pose = base @ pose @ model_in_placement

    frames = {MODEL_FRAME: model_pose}
    for fname in graph.nodes:
        frames[fname] = model_pose @ graph.pose(fname)

    def expressed(fname: str | None, default: str, fctx: _Context, fel: ET.Element) -> Transform:
        key = fname or default
        if key not in frames:
            raise fctx.error(f"unknown frame '{key}'", fel)
        return frames[key]

    link_objects: dict[str, Link] = {}
    for link in link_elements:
        lname = link.get("name")
        lctx = ctx.child(link)
        shapes: dict[str, list[Shape]] = {"collision": [], "visual": []}
        for role in ("collision", "visual"):
            for item in link.findall(role):
                sctx = lctx.child(item)
                spose, srel, spctx, spel = _pose_element(sctx, item)
                frame = expressed(srel, lname, spctx, spel if spel is not None else item)
                world = frame @ spose
                shapes[role].append(Shape(
                    name=item.get("name") or f"{role}_{len(shapes[role])}", role=role,
                    geometry=_geometry(sctx, item), pose_in_link=frames[lname].inverse() @ world,
                    pose=world, rgba=_rgba(sctx, item) if role == "visual" else None,
                    friction=_friction(sctx, item) if role == "collision" else None))
        link_objects[lname] = Link(lname, frames[lname], graph.pose(lname), _inertial(lctx, link),
                                   tuple(shapes["collision"]), tuple(shapes["visual"]))

    joint_objects: dict[str, Joint] = {}
    for joint in joint_elements:
        jname = joint.get("name")
        jctx = ctx.child(joint)
        jtype = joint.get("type")
        if jtype not in ("revolute", "continuous", "prismatic", "ball", "fixed"):
            raise jctx.error(f"joint type {jtype!r} is not supported (revolute, continuous, "
                             "prismatic, ball, fixed)", joint)
        parent_el = joint.find("parent")
        if parent_el is None or not (parent_el.text or "").strip():
            raise jctx.error("missing <parent>", joint)
        parent = parent_el.text.strip()
        if parent != WORLD_FRAME:
            if parent not in frame_link:
                raise jctx.child(parent_el).error(f"unknown frame '{parent}'", parent_el)
            parent = frame_link[parent]
        child = frame_link[jname]
        if child is None or child not in link_objects:
            raise jctx.error(f"<child> must be a link of the model, got '{attached[jname]}'", joint)
        if parent == child:
            raise jctx.error(f"parent and child are the same link '{child}'", joint)
        axis_world = None
        lower, upper, damping = -math.inf, math.inf, 0.0
        if jtype in ("revolute", "continuous", "prismatic"):
            axis = joint.find("axis")
            if axis is None or axis.find("xyz") is None:
                raise jctx.error(f"a {jtype} joint needs <axis><xyz>", joint)
            actx = jctx.child(axis)
            xyz_el = axis.find("xyz")
            xctx = actx.child(xyz_el, "expressed_in")
            xyz = np.asarray(_floats(xctx, xyz_el, 3))
            if np.linalg.norm(xyz) == 0:
                raise xctx.error("the axis must not be zero", xyz_el)
            frame = expressed(xyz_el.get("expressed_in"), jname, xctx, xyz_el)
            axis_world = frame.rotation @ (xyz / np.linalg.norm(xyz))
            limit = axis.find("limit")
            if limit is not None and jtype != "continuous":
                lim_ctx = actx.child(limit)
                lower = _number(lim_ctx, limit, "lower", -UNLIMITED)
                upper = _number(lim_ctx, limit, "upper", UNLIMITED)
                if lower > upper:
                    raise lim_ctx.error(f"<lower> {lower} exceeds <upper> {upper}", limit)
            lower = -math.inf if lower <= -UNLIMITED else lower
            upper = math.inf if upper >= UNLIMITED else upper
            dynamics = axis.find("dynamics")
            if dynamics is not None:
                damping = _number(actx.child(dynamics), dynamics, "damping", 0.0)
        joint_objects[jname] = Joint(jname, jtype, parent, child, frames[jname], axis_world,
                                     lower, upper, damping)

    return Model(name=name, static=static, pose=model_pose, canonical_link=canonical,
                 links=link_objects, joints=joint_objects, frames=frames,
                 frame_attached_link=frame_link, plugins=_plugins(ctx, element))


# --- entry points --------------------------------------------------------------------------------

def parse_world(text: str, source: str = "<string>") -> World:
    """Parse SDFormat text holding one ``<world>``; ``source`` names it in errors."""
    doc = _Document(text, source)
    root = doc.root
    ctx = _Context(doc)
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
        _floats(wctx.child(gravity_el), gravity_el, 3))
    max_step = 0.001
    physics = world.find("physics")
    if physics is not None:
        max_step = _number(wctx.child(physics), physics, "max_step_size", 0.001)
        if max_step <= 0:
            raise wctx.child(physics).error(f"<max_step_size> must be > 0, got {max_step}", physics)

    world_frames = _FrameGraph(WORLD_FRAME, "the world")
    for frame in world.findall("frame"):
        fctx = wctx.child(frame)
        pose, rel, pctx, pel = _pose_element(fctx, frame)
        target = frame.get("attached_to") or WORLD_FRAME
        if not frame.get("name"):
            raise fctx.error("a <frame> needs a name", frame)
        world_frames.add(frame.get("name"), _FrameNode(pose, rel or target, pctx, frame, pel), fctx)
    models: dict[str, Model] = {}
    model_poses: dict[str, Transform] = {}
    for element in world.findall("model"):
        mctx = ctx.child(element)  # model paths start at the model: shorter, still unique
        model = _read_model(mctx, element, world_frames, model_poses)
        if model.name in models:
            raise mctx.error(f"two models are named '{model.name}'", element)
        models[model.name] = model
        model_poses[model.name] = model.pose
    frames = {name: world_frames.pose(name) for name in world_frames.nodes}
    return World(name=world.get("name") or "default", source=source, gravity=gravity,
                 max_step_size_s=max_step, models=models, plugins=_plugins(wctx, world), frames=frames)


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
