"""A MuJoCo model (MJCF text) built from a parsed SDF world — the only description of the rover
the simulation has (no second, hand-written model).

Mapping:

* every link becomes a body; a non-static model's kinematic tree follows its joints (revolute /
  continuous → hinge, prismatic → slide, ball → ball, fixed → welded child), its root links get
  a free joint; static models' links are bodies welded to the world;
* inertia is taken from ``<inertial>`` exactly (``inertiafromgeom="false"``): geometry never adds
  mass;
* collision shapes are geoms in group 3 (hidden in renders) that collide; visual shapes are geoms
  in group 0 that do not; planes collide as infinite planes, as in Gazebo;
* a DiffDrive wheel's cylinder meets the ground through a thin tyre disc on its centre plane
  (group 4; :attr:`PhysicsOptions.wheel_ground_contact` says why) and everything else through
  the whole cylinder;
* each DiffDrive wheel joint gets a velocity servo; DiffDrive itself runs in Python
  (:mod:`marsnav.sim.diff_drive`);
* a contact's sliding friction is the smaller of its two shapes' ``μ``, as in DART (MuJoCo's
  own rule takes the larger): where a world's shapes differ in ``μ`` (a disturbance's wheel
  friction), each collision geom gets a ``priority`` that ranks the smaller ``μ`` higher
  (:func:`friction_priorities`); a world whose shapes all share one ``μ`` gets none.

Names: body ``"<model>/<link>"``, joint ``"<model>/<joint>"``, geom ``"<model>/<link>/<shape>"``
(collision shapes are prefixed ``c:``, visual ones ``v:``; a wheel's tyre disc is
``"<model>/<link>/c:<shape>/tyre"``), actuator ``"<model>/<joint>"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from marsnav.sdf.frames import Transform
from marsnav.sdf.reader import Geometry, Link, Model, SdfError, Shape, World

WHEEL_GROUND_CONTACTS = ("centre_line", "cylinder")
"""How a DiffDrive wheel's cylinder meets the ground (:attr:`PhysicsOptions.wheel_ground_contact`)."""


@dataclass(frozen=True)
class PhysicsOptions:
    """The choices the SDF does not make, each calibrated so that the MuJoCo stand-in drives and
    turns as Gazebo's own engine (DART, :mod:`marsnav.sim.dart`) does on the same world.

    The reference is DART's contact model as ign-physics5 sets it up: rigid (LCP) contacts with
    Coulomb friction over a pyramid of two tangent directions, ``μ`` from the SDF (``<mu>``,
    default 1), no torsional or rolling friction, and each wheel joint held at DiffDrive's speed
    by a velocity constraint of unlimited force. MuJoCo's contacts are soft; the fields below say
    how each is chosen to behave like that. The measured agreement (``marsnav bench sim``) and
    the alternatives that were tried are in ``results/f2/README.md``.
    """

    timestep_s: float = 0.002
    """MuJoCo step (s). 2 ms resolves the wheel servo's time constant and MuJoCo's default contact
    time constant (``solref`` 0.02 s needs ``dt ≤ 0.01 s``) with margin, at 500 steps per 1 Hz
    cycle. DART runs the world's ``<max_step_size>``; halving this step changes the tracking far
    less than the calibration tolerance and halves MuJoCo's speed, so MuJoCo keeps its own."""
    integrator: str = "implicitfast"
    """Implicit in the velocity-dependent forces, so that the wheel servo stays stable. (Euler,
    explicit in the servo, lets the rover shudder while turning in place.)"""
    cone: str = "pyramidal"
    """Friction cone: pyramidal, the shape of DART's (two tangent directions, four edges)."""
    noslip_iterations: int = 0
    """Iterations of MuJoCo's no-slip post-solver (0 = off). With the wheel's ground contact on
    its centre line the tracking needs none, and every iteration costs speed."""
    condim: int = 3
    """Contact dimensions of every collision shape: 3 = normal and sliding friction, as DART's
    point contacts (4 and 6 would add MuJoCo's torsional and rolling friction, which DART has
    not)."""
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    """Sliding, torsional, rolling friction of every collision shape without ``<mu>``: sliding
    1, the SDF default DART applies; the other two only act with ``condim`` 4 or 6."""
    wheel_ground_contact: str = "centre_line"
    """How a DiffDrive wheel's cylinder meets the ground (planes):

    * ``"centre_line"``: through a thin disc on the tyre's centre plane (half-width
      :data:`TYRE_HALF_WIDTH_M`), while the whole cylinder still meets everything else (boulders).
      DART's rigid cylinder rests on a single rim, either one (which one flips with the chassis'
      micro-radian roll; the SDF's wheels are tilted by 96 µrad, roll −1.5707), so the two wheels'
      contacts are always one wheel separation apart and the rover turns at DiffDrive's rate. The
      centre line keeps that separation and is the mean of the two rims.
    * ``"cylinder"``: MuJoCo's own cylinder–plane contacts. Soft contacts sink the cylinder
      deeper than its tilt, so both rims of a wheel share the load; their scrub balances at an
      effective track of ``(0.5² + 0.7²) / 0.6 = 1.233 m`` instead of 1.2 m, and the rover turns
      more slowly than DART (and than DiffDrive commands).
    """
    wheel_kv: float = 50.0
    """Velocity-servo gain of each DiffDrive wheel (N·m per rad/s). Gazebo holds the joint at the
    commanded speed with a velocity constraint; with the rover's inertia reflected to a wheel
    (≈ 0.4 kg·m²) this servo's time constant is ≈ 8 ms, four steps. A stiffer servo is not closer
    to DART here: under ``implicitfast`` its damping enters the step's effective inertia, and at
    every start the tyre creeps forward through the soft friction, so the rover covers more than
    the wheels' turn (centimetres per start at 200, decimetres at 1000)."""
    wheel_max_torque_n_m: float = 20.0
    """Torque limit of each wheel servo (N·m): 50 N at the tyre, ten times the ≈ 5 N of friction
    a wheel's share of the rover's weight allows under Mars gravity, so it never limits driving
    (the tyre slips first, as under Gazebo's unlimited velocity command) but keeps a stalled
    wheel's torque finite."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep_s) and 0 < self.timestep_s <= 0.01):
            raise ValueError(f"PhysicsOptions.timestep_s must be in (0, 0.01] s, got {self.timestep_s!r}")
        if self.integrator not in ("Euler", "implicit", "implicitfast", "RK4"):
            raise ValueError(f"PhysicsOptions.integrator must be Euler, implicit, implicitfast or RK4, "
                             f"got {self.integrator!r}")
        if self.cone not in ("pyramidal", "elliptic"):
            raise ValueError(f"PhysicsOptions.cone must be pyramidal or elliptic, got {self.cone!r}")
        if self.condim not in (1, 3, 4, 6):
            raise ValueError(f"PhysicsOptions.condim must be 1, 3, 4 or 6, got {self.condim!r}")
        if self.wheel_ground_contact not in WHEEL_GROUND_CONTACTS:
            raise ValueError(f"PhysicsOptions.wheel_ground_contact must be one of "
                             f"{', '.join(WHEEL_GROUND_CONTACTS)}, got {self.wheel_ground_contact!r}")
        if self.wheel_kv <= 0 or self.wheel_max_torque_n_m <= 0:
            raise ValueError("PhysicsOptions.wheel_kv and wheel_max_torque_n_m must be > 0")
        if self.noslip_iterations < 0:
            raise ValueError("PhysicsOptions.noslip_iterations must be >= 0")


DEFAULT_PHYSICS = PhysicsOptions()


@dataclass
class BuiltModel:
    """The MJCF text and the names the simulation needs to find things in it."""

    xml: str
    body_of_link: dict[tuple[str, str], str] = field(default_factory=dict)
    collision_geoms: dict[str, list[str]] = field(default_factory=dict)
    """model name -> names of its collision geoms."""
    actuator_of_joint: dict[tuple[str, str], str] = field(default_factory=dict)


def _f(values) -> str:  # noqa: ANN001 - numbers or arrays
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _pose_attrs(transform: Transform) -> str:
    return f'pos="{_f(transform.translation)}" quat="{_f(transform.quaternion_wxyz())}"'


def _z_to(normal: tuple[float, float, float]) -> Transform:
    """A rotation taking +z to ``normal`` (MuJoCo planes face +z in their own frame)."""
    n = np.asarray(normal, dtype=np.float64)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, n)
    c = float(np.dot(z, n))
    if np.linalg.norm(v) < 1e-12:
        return Transform.identity() if c > 0 else Transform(np.diag([1.0, -1.0, -1.0]), np.zeros(3))
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return Transform(np.eye(3) + vx + vx @ vx / (1 + c), np.zeros(3))


def _geom_size(geometry: Geometry) -> tuple[str, str]:
    s = geometry.size
    if geometry.kind == "box":
        return "box", _f(np.asarray(s) / 2)
    if geometry.kind == "sphere":
        return "sphere", _f(s)
    if geometry.kind in ("cylinder", "capsule"):
        return geometry.kind, _f((s[0], s[1] / 2))
    # A plane's size is only drawn (it collides as infinite); the third number is the grid spacing.
    return "plane", _f((s[0] / 2, s[1] / 2, 1.0))


# Collision bitmasks (MuJoCo collides a pair when the contype of one and the conaffinity of the
# other share a bit): planes (the ground) meet bit 2 only, wheel cylinders bit 1 only, tyres bit 2
# only, every other shape both. So under "centre_line" a wheel meets the ground through its tyre
# and everything else (boulders, other bodies) through its whole cylinder.
_MASKS = {"plane": (0, 2), "other": (3, 1), "wheel": (1, 1), "tyre": (2, 0)}
TYRE_HALF_WIDTH_M = 0.0005
"""Half-width (m) of the thin disc that carries a DiffDrive wheel's ground contact on its centre
plane (:attr:`PhysicsOptions.wheel_ground_contact` ``"centre_line"``)."""


def _mu(shape: Shape, options: PhysicsOptions) -> float:
    """A collision shape's sliding friction: its ``<mu>``, else the SDF default DART applies."""
    return shape.friction if shape.friction is not None else options.friction[0]


def friction_priorities(world: World, options: PhysicsOptions = DEFAULT_PHYSICS) -> dict[float, int]:
    """MuJoCo geom priority per sliding friction ``μ`` of the world's collision shapes: the
    higher priority the smaller ``μ`` (0 for the largest), so that a contact takes the smaller of
    its two shapes' ``μ``, as DART does (MuJoCo uses the higher-priority geom's parameters, and
    the larger friction between equals)."""
    mus = {_mu(shape, options) for model in world.models.values() for link in model.links.values()
           for shape in link.collisions}
    return {mu: rank for rank, mu in enumerate(sorted(mus, reverse=True))}


def _geom(model: Model, link: Link, shape: Shape, options: PhysicsOptions, wheel: bool = False,
          priorities: dict[float, int] | None = None) -> list[str]:
    """The geom lines of one shape (a wheel's collision cylinder may add its tyre disc)."""
    kind, size = _geom_size(shape.geometry)
    pose = shape.pose_in_link
    if kind == "plane":
        pose = pose @ _z_to(shape.geometry.normal)
    name = f"{model.name}/{link.name}/{'c' if shape.role == 'collision' else 'v'}:{shape.name}"
    attrs = f'name={quoteattr(name)} type="{kind}" size="{size}" {_pose_attrs(pose)}'
    if shape.role == "visual":
        rgba = shape.rgba or (0.7, 0.7, 0.7, 1.0)
        material = ' material="grid"' if kind == "plane" else ""
        return [f'<geom {attrs} group="0" contype="0" conaffinity="0" rgba="{_f(rgba)}"{material}/>']
    mu = _mu(shape, options)
    contact = f'condim="{options.condim}" friction="{_f((mu, *options.friction[1:]))}"'
    priority = (priorities or {}).get(mu, 0)
    if priority:
        contact += f' priority="{priority}"'
    tyre = wheel and kind == "cylinder" and options.wheel_ground_contact == "centre_line"
    role = "plane" if kind == "plane" else "wheel" if tyre else "other"
    lines = [f'<geom {attrs} group="3" contype="{_MASKS[role][0]}" conaffinity="{_MASKS[role][1]}" '
             f'{contact} rgba="0.5 0.5 0.5 0.3"/>']
    if tyre:
        radius = shape.geometry.size[0]
        lines.append(f'<geom name={quoteattr(name + "/tyre")} type="cylinder" '
                     f'size="{_f((radius, TYRE_HALF_WIDTH_M))}" {_pose_attrs(pose)} group="4" '
                     f'contype="{_MASKS["tyre"][0]}" conaffinity="{_MASKS["tyre"][1]}" {contact} '
                     'rgba="0.5 0.5 0.5 0.3"/>')
    return lines


def _inertial(link: Link) -> str:
    i = link.inertial
    # Rotate the inertia tensor into the link frame; MuJoCo takes the full tensor there.
    r = i.pose_in_link.rotation
    tensor = r @ i.inertia @ r.T
    full = (tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2])
    return (f'<inertial pos="{_f(i.pose_in_link.translation)}" mass="{_f([i.mass])}" '
            f'fullinertia="{_f(full)}"/>')


def _tree(model: Model) -> tuple[list[str], dict[str, list[str]], dict[str, str]]:
    """Root links, children per link, and the joint that attaches each non-root link."""
    parent_joint: dict[str, str] = {}
    children: dict[str, list[str]] = {name: [] for name in model.links}
    roots_to_world: list[str] = []
    for joint in model.joints.values():
        if joint.child in parent_joint:
            raise SdfError(f"{model.name}: link '{joint.child}' is the child of two joints "
                           f"('{parent_joint[joint.child]}' and '{joint.name}'); kinematic loops "
                           "are not supported")
        parent_joint[joint.child] = joint.name
        if joint.parent == "world":
            roots_to_world.append(joint.child)
        else:
            children[joint.parent].append(joint.child)
    roots = [name for name in model.links if name not in parent_joint]
    # A cycle leaves links unreachable from every root.
    reachable, stack = set(), roots + roots_to_world
    while stack:
        name = stack.pop()
        reachable.add(name)
        stack.extend(children[name])
    if reachable != set(model.links):
        raise SdfError(f"{model.name}: the joints form a loop through "
                       f"{sorted(set(model.links) - reachable)}; kinematic loops are not supported")
    return roots + roots_to_world, children, parent_joint


def _body(model: Model, name: str, parent_pose: Transform, children: dict[str, list[str]],
          parent_joint: dict[str, str], options: PhysicsOptions, out: list[str], built: BuiltModel,
          indent: str, free_root: bool = True, wheels: frozenset[str] = frozenset(),
          priorities: dict[float, int] | None = None) -> None:
    link = model.links[name]
    body = f"{model.name}/{name}"
    built.body_of_link[(model.name, name)] = body
    local = parent_pose.inverse() @ link.pose
    out.append(f"{indent}<body name={quoteattr(body)} {_pose_attrs(local)}>")
    inner = indent + "  "
    joint_name = parent_joint.get(name)
    if not model.static:
        if joint_name is None and free_root:
            out.append(f'{inner}<freejoint name={quoteattr(model.name + "/" + name + "/free")}/>')
        elif joint_name is not None:
            joint = model.joints[joint_name]
            pos = link.pose.inverse().apply(joint.pose.translation)
            jname = quoteattr(f"{model.name}/{joint.name}")
            if joint.type in ("revolute", "continuous", "prismatic"):
                axis = link.pose.rotation.T @ joint.axis
                kind = "slide" if joint.type == "prismatic" else "hinge"
                limits = ""
                if math.isfinite(joint.lower) or math.isfinite(joint.upper):
                    lo = joint.lower if math.isfinite(joint.lower) else -1e10
                    hi = joint.upper if math.isfinite(joint.upper) else 1e10
                    limits = f' limited="true" range="{_f((lo, hi))}"'
                out.append(f'{inner}<joint name={jname} type="{kind}" pos="{_f(pos)}" axis="{_f(axis)}" '
                           f'damping="{_f([joint.damping])}"{limits}/>')
            elif joint.type == "ball":
                out.append(f'{inner}<joint name={jname} type="ball" pos="{_f(pos)}"/>')
            # fixed: no joint, the child body is welded to its parent
    out.append(inner + _inertial(link))
    for shape in (*link.collisions, *link.visuals):
        out.extend(inner + line for line in _geom(model, link, shape, options, name in wheels, priorities))
        if shape.role == "collision":
            built.collision_geoms.setdefault(model.name, []).append(
                f"{model.name}/{link.name}/c:{shape.name}")
    for child in children[name]:
        _body(model, child, link.pose, children, parent_joint, options, out, built, inner, wheels=wheels,
              priorities=priorities)
    out.append(f"{indent}</body>")


def build_mjcf(world: World, options: PhysicsOptions = DEFAULT_PHYSICS,
               wheel_joints: dict[str, tuple[str, ...]] | None = None,
               offscreen_size: tuple[int, int] = (1280, 960)) -> BuiltModel:
    """The MJCF of ``world``.

    Args:
        world: the parsed SDF world.
        options: physics choices.
        wheel_joints: model name -> joint names that get a velocity servo (DiffDrive's joints).
        offscreen_size: largest render size ``(width, height)`` in pixels.
    """
    built = BuiltModel(xml="")
    g = world.gravity
    width, height = offscreen_size
    lines = [
        f'<mujoco model={quoteattr(world.name)}>',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_f([options.timestep_s])}" gravity="{_f(g)}" integrator="{options.integrator}" cone="{options.cone}" noslip_iterations="{options.noslip_iterations}"/>',
        f'  <visual><global offwidth="{width}" offheight="{height}"/><quality shadowsize="0"/>'
        '<headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4"/></visual>',
        '  <asset>',
        # A 1 m checker on every plane gives the video a scale; the plane's colour tints it.
        '    <texture name="grid" type="2d" builtin="checker" width="256" height="256" '
        'rgb1="1 1 1" rgb2="0.86 0.86 0.86"/>',
        '    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>',
        '  </asset>',
        '  <worldbody>',
        '    <light name="sun" directional="true" pos="12.5 12.5 40" dir="-0.3 0.2 -1" castshadow="false"/>',
    ]
    body_lines: list[str] = []
    priorities = friction_priorities(world, options)
    for model in world.models.values():
        if not model.links:
            continue
        roots, children, parent_joint = _tree(model)
        wheels = frozenset(model.joints[j].child for j in (wheel_joints or {}).get(model.name, ())
                           if j in model.joints)
        for root in roots:
            if root in parent_joint:  # attached to the world by a joint: a body under the world
                joint = model.joints[parent_joint[root]]
                if joint.type != "fixed" and not model.static:
                    raise SdfError(f"{model.name}: joint '{joint.name}' to the world is only "
                                   "supported as a fixed joint")
                below = {k: v for k, v in parent_joint.items() if k != root}
                _body(model, root, Transform.identity(), children, below, options, body_lines,
                      built, "    ", free_root=False, wheels=wheels, priorities=priorities)
            else:
                _body(model, root, Transform.identity(), children, parent_joint, options, body_lines,
                      built, "    ", wheels=wheels, priorities=priorities)
    lines += body_lines
    lines.append("  </worldbody>")
    actuators = []
    for model_name, joints in (wheel_joints or {}).items():
        for joint in joints:
            if joint not in world.models[model_name].joints:
                raise SdfError(f"{world.source}: <model name='{model_name}'>: DiffDrive joint "
                               f"'{joint}' is not a joint of the model")
            name = f"{model_name}/{joint}"
            built.actuator_of_joint[(model_name, joint)] = name
            t = options.wheel_max_torque_n_m
            actuators.append(f'    <velocity name={quoteattr(name)} joint={quoteattr(name)} '
                             f'kv="{_f([options.wheel_kv])}" forcerange="{_f((-t, t))}" ctrllimited="false"/>')
    if actuators:
        lines += ["  <actuator>", *actuators, "  </actuator>"]
    lines.append("</mujoco>")
    built.xml = "\n".join(lines) + "\n"
    return built
