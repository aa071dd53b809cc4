"""The MuJoCo stand-in for Gazebo: one SDF world, its DiffDrive and PosePublisher, real contacts.

>>> sim = load_world("sdf/mars_world.sdf")       # doctest: +SKIP
>>> sim.apply(0.5, 0.0); sim.advance(1.0)         # doctest: +SKIP
>>> sim.pose()                                    # doctest: +SKIP
(x_m, y_m, yaw_rad)

Every physics step does what a Gazebo step does for this world: DiffDrive's wheel speeds (from
the previous step's ``PostUpdate``) drive the wheel servos, MuJoCo integrates, then DiffDrive
limits the held command into new wheel speeds and PosePublisher publishes when its period is
due. Rover–obstacle contacts are checked every step while an obstacle is within reach; an
obstacle is every collision shape of every other model but the ground plane, whatever its name
(a world the check refuses, run anyway, reports every touch).

A diverging step (MuJoCo's "Nan, Inf or huge value in QACC" and its kin) raises
:class:`~marsnav.sim.faults.PhysicsDivergence`, and any other MuJoCo warning while stepping (a
full contact or constraint buffer) :class:`~marsnav.sim.faults.PhysicsFault`: MuJoCo would
otherwise reset the state to the start (or drop contacts) and go on, which an episode reports as
a rover that jumped off the map. MuJoCo's warnings are taken by this module's handler, so that
MuJoCo writes no ``MUJOCO_LOG.TXT`` into the working directory.

The stand-in is calibrated against Gazebo's own engine, DART through ign-physics5
(:mod:`marsnav.sim.dart`): :class:`~marsnav.sim.mjcf.PhysicsOptions` documents each choice (the
tyre's ground contact on its centre line, sliding friction only, a soft-enough wheel servo) and
why; ``marsnav bench sim`` measures both engines' tracking and speed side by side, and
``results/f2/README.md`` keeps the measured calibration table. The heading controller closes the
loop on the measured yaw, so a residual tracking error never accumulates over an episode.

Videos are rendered after the episode from states kept by :meth:`Simulation.record_states`;
:meth:`Simulation.qpos_at` places the same model at link poses recorded elsewhere (DART), so a
DART episode is drawn by the same renderer.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Mapping
from pathlib import Path

import mujoco  # marsnav/sim/__init__.py has already chosen the GL backend (marsnav.sim._gl)
import numpy as np
from numpy.typing import NDArray

from marsnav.sdf.frames import Transform
from marsnav.sdf.plugins import DiffDriveParams, PosePublisherParams, driven_model
from marsnav.sdf.reader import Model, SdfError, World, parse_world, read_world
from marsnav.sdf.world import scenario_from_world
from marsnav.sim.contact import Contact
from marsnav.sim.diff_drive import DiffDrive
from marsnav.sim.faults import PhysicsDivergence, PhysicsFault
from marsnav.sim.mjcf import DEFAULT_PHYSICS, BuiltModel, PhysicsOptions, build_mjcf
from marsnav.sim.pose_publisher import PosePublisher, PoseSample
from marsnav.sim.render import MapCamera
from marsnav.sim.timestep import whole_steps

TRAIL_PERIOD_S = 0.1
"""The reference point is recorded this often for the video's trail (10 Hz)."""
PROXIMITY_MARGIN_M = 0.25
"""Contacts are checked every step once the plan-view bounding circles of rover and obstacle are
closer than this; the rover covers at most 0.05 m between two proximity checks (0.1 s at
0.5 m/s), and tilting on its wheels moves its outline by far less than the rest."""
CONTACT_GAP_S = 0.5
"""A link touching the same obstacle again counts as a new contact only after this long apart:
a rover pushing against a rock makes and breaks its contact points every few steps."""
DIVERGENCE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                       mujoco.mjtWarning.mjWARN_BADQACC)
"""MuJoCo's warnings of a diverged state (non-finite or beyond ``mjMAXVAL``)."""

_warnings = threading.local()


def _take_warning(text: str) -> None:
    """MuJoCo's warning handler: keep the text for the fault it becomes (see :meth:`Simulation.
    advance`). Without a handler MuJoCo prints it and appends it to ``MUJOCO_LOG.TXT`` in the
    working directory."""
    _warnings.last = str(text).strip()


mujoco.set_mju_user_warning(_take_warning)


def plan_radius(model: mujoco.MjModel, data: mujoco.MjData, geom: int, centre: NDArray[np.float64]) -> float:
    """Radius around ``centre`` (its x, y) of the circle that holds the geom seen from above (m).

    Exact for boxes and cylinders (corners of the box that bounds them, in the world), spheres
    and capsules use their bounding sphere; planes are unbounded.
    """
    kind, size = model.geom_type[geom], model.geom_size[geom]
    pos, rot = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        half = size
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        half = np.array([size[0], size[0], size[1]])
    else:
        offset = np.hypot(*(pos[:2] - centre[:2]))
        return float(offset + model.geom_rbound[geom]) if kind != mujoco.mjtGeom.mjGEOM_PLANE else math.inf
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER and abs(rot[2, 2]) > 1 - 1e-9:
        # An upright cylinder: its circle, not the square around it.
        return float(np.hypot(*(pos[:2] - centre[:2])) + size[0])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    world = corners @ rot.T + pos
    return float(np.max(np.hypot(world[:, 0] - centre[0], world[:, 1] - centre[1])))


def _yaw(rotation: NDArray[np.float64]) -> float:
    return math.atan2(rotation[1, 0], rotation[0, 0])


class Simulation:
    """A world file running in MuJoCo; see :func:`load_world`.

    Args:
        world: the parsed SDF world; it must hold exactly one model with a DiffDrive plugin.
        options: physics choices (timestep, friction, wheel servo).
    """

    def __init__(self, world: World, options: PhysicsOptions = DEFAULT_PHYSICS) -> None:
        self.world = world
        self.options = options
        self.rover = self._driven_model(world)
        drive_plugin = self.rover.plugin("DiffDrive")
        self.diff_drive = DiffDrive(DiffDriveParams.from_plugin(drive_plugin))
        pose_plugin = self.rover.plugin("PosePublisher")
        self.pose_publisher = (PosePublisher(PosePublisherParams.from_plugin(pose_plugin, self.rover.name))
                               if pose_plugin is not None else None)
        p = self.diff_drive.params
        self.built: BuiltModel = build_mjcf(world, options, {self.rover.name: p.left_joints + p.right_joints})
        try:
            self.model = mujoco.MjModel.from_xml_string(self.built.xml)
        except ValueError as error:  # MuJoCo names the MJCF element; say which world it came from
            raise SdfError(f"{world.source}: MuJoCo rejected the model built from it: {error}") from None
        # A diverged state must stay diverged until advance() sees it, not be reset to the start.
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.data = mujoco.MjData(self.model)
        self._failure: str | None = None
        mujoco.mj_forward(self.model, self.data)
        self._left = np.array([self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{self.rover.name}/{j}") for j in p.left_joints])
        self._right = np.array([self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{self.rover.name}/{j}") for j in p.right_joints])
        # The model origin (the published pose) is rigidly attached to the canonical link.
        canonical = self.rover.canonical_link
        self._canonical_body = self._id(mujoco.mjtObj.mjOBJ_BODY, self.built.body_of_link[(self.rover.name, canonical)])
        self._model_in_canonical = self.rover.links[canonical].pose.inverse() @ self.rover.pose
        self._setup_contacts()
        self._step_ns = round(options.timestep_s * 1e9)
        self._step = 0
        self._contacts: list[Contact] = []
        self._last_touch: dict[tuple[int, int], int] = {}
        self._contact_steps = 0
        self._gap_steps = max(1, round(CONTACT_GAP_S / options.timestep_s))
        self._trail_every = max(1, round(TRAIL_PERIOD_S / options.timestep_s))
        self.trail: list[tuple[float, float]] = [self.pose()[:2]]
        self._near = self._near_obstacle(*self.trail[0])
        self._renderer = None
        self._scratch: mujoco.MjData | None = None
        self._state_every = 0
        self.states: list[tuple[float, np.ndarray, int]] = []
        """``(time_s, qpos, trail length)`` samples kept by :meth:`record_states` (for video)."""

    # -- setup ----------------------------------------------------------------------------------
    @staticmethod
    def _driven_model(world: World) -> Model:
        rover = driven_model(world)
        if rover.static:
            raise SdfError(f"{world.source}: <model name='{rover.name}'>: a DiffDrive model cannot be static")
        return rover

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        index = mujoco.mj_name2id(self.model, kind, name)
        if index < 0:
            raise SdfError(f"{self.world.source}: internal: {name!r} missing from the MuJoCo model")
        return index

    def _setup_contacts(self) -> None:
        """Tag geoms: 1 = rover collision shape, 2 = obstacle (every other model's collision
        shape but a plane, the ground); a contact pair summing to 3 counts."""
        self._role = np.zeros(self.model.ngeom, dtype=np.int64)
        self._geom_owner: dict[int, str] = {}
        for model_name, geoms in self.built.collision_geoms.items():
            for geom in geoms:
                gid = self._id(mujoco.mjtObj.mjOBJ_GEOM, geom)
                if model_name == self.rover.name:
                    self._role[gid] = 1
                elif self.model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_PLANE:
                    self._role[gid] = 2
                # model or link name for reporting
                self._geom_owner[gid] = geom.split("/")[1] if self._role[gid] == 1 else model_name
        self.obstacle_names = sorted({self._geom_owner[g] for g in np.flatnonzero(self._role == 2).tolist()})
        """Every model the rover can touch, but the ground (boulders and any other)."""
        # Plan-view bounding circles (rover around its reference point, obstacles around their
        # geoms' centres): contacts are only checked while these come within PROXIMITY_MARGIN_M.
        origin = self.model_transform().translation
        rover = np.flatnonzero(self._role == 1)
        self._obstacles = np.flatnonzero(self._role == 2)
        rover_radius = max(plan_radius(self.model, self.data, g, origin) for g in rover)
        self._reach = np.array([rover_radius + plan_radius(self.model, self.data, g, self.data.geom_xpos[g])
                                for g in self._obstacles]) + PROXIMITY_MARGIN_M

    # -- the public interface ----------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Sim time (s)."""
        return self._step * self._step_ns * 1e-9

    @property
    def timestep_s(self) -> float:
        """The physics step (s): :attr:`PhysicsOptions.timestep_s` (DART's is the world's)."""
        return self.options.timestep_s

    def apply(self, linear_m_s: float, angular_rad_s: float) -> None:
        """Publish a Twist to DiffDrive (``linear.x`` m/s, ``angular.z`` rad/s); held until the next.

        A non-finite command raises ``ValueError`` and leaves the previous command in force.
        """
        self.diff_drive.command(linear_m_s, angular_rad_s)

    def advance(self, seconds: float) -> None:
        """Run the physics for ``seconds`` (a whole number of timesteps).

        Steps run one at a time while DiffDrive's limiters are ramping or the rover is within
        reach of a boulder (contacts are checked every step there); otherwise the wheel speeds
        are constant, so MuJoCo runs the steps up to the next trail or pose sample in one call —
        the same physics, without Python between the steps.
        """
        remaining = whole_steps("advance", seconds, self.options.timestep_s)
        if self._failure is not None:
            raise PhysicsFault(f"{self.world.source}: this simulation failed earlier and cannot step "
                               f"again ({self._failure}); build a new one")
        model, data, drive = self.model, self.data, self.diff_drive
        ctrl, left, right = data.ctrl, self._left, self._right
        dt = self.options.timestep_s
        while remaining > 0:
            ctrl[left] = drive.left_speed_rad_s
            ctrl[right] = drive.right_speed_rad_s
            # At DiffDrive's fixed point its update is a no-op, so it is skipped while steady.
            if drive.steady and not self._near:
                count = min(remaining, self._steps_to_next_sample())
                mujoco.mj_step(model, data, count)
                self._step += count
                self._check_warnings()
            else:
                count = 1
                mujoco.mj_step(model, data)
                self._step += 1
                self._check_warnings()
                if not drive.steady:
                    drive.update(dt)
                if self._near:
                    self._check_contacts()
            remaining -= count
            self._after_steps()
        mujoco.mj_kinematics(model, data)  # pose() after advance() is the pose at its end

    def _check_warnings(self) -> None:
        """Raise the fault of a MuJoCo warning of the last steps (module docstring); the
        simulation then refuses to step again."""
        counts = self.data.warning.number  # one array: iterating the structs costs 0.2 ms a step
        if not counts.any():
            return
        kinds = [mujoco.mjtWarning(i) for i, n in enumerate(counts) if n]
        text = (getattr(_warnings, "last", "") or ", ".join(k.name for k in kinds)).rstrip(".")
        diverged = any(k in DIVERGENCE_WARNINGS for k in kinds)
        what = "the simulation diverged" if diverged else "MuJoCo could not step the world faithfully"
        self._failure = f"{what} at t = {self.time_s:.3f} s: MuJoCo: {text}"
        _warnings.last = ""
        raise (PhysicsDivergence if diverged else PhysicsFault)(f"{self.world.source}: {self._failure}")

    def record_states(self, period_s: float) -> None:
        """Keep the joint positions every ``period_s`` from now on (and now), so that a video can
        be rendered after the episode (:meth:`render_state`) instead of inside the control loop."""
        self._state_every = whole_steps("record_states", period_s, self.options.timestep_s, at_least=1)
        self._keep_state()

    def _keep_state(self) -> None:
        self.states.append((self.time_s, self.data.qpos.copy(), len(self.trail)))

    def _steps_to_next_sample(self) -> int:
        to_trail = self._trail_every - self._step % self._trail_every
        if self._state_every:
            to_trail = min(to_trail, self._state_every - self._step % self._state_every)
        if self.pose_publisher is None or self.pose_publisher.params.update_period_ns == 0:
            return to_trail
        due_ns = self.pose_publisher.next_due_ns()
        to_pose = max(1, -(-(due_ns - self._step * self._step_ns) // self._step_ns))
        return min(to_trail, to_pose)

    def _after_steps(self) -> None:
        """PosePublisher, the trail and the boulder-proximity flag, at their sample times."""
        time_ns = self._step * self._step_ns
        trail_due = self._step % self._trail_every == 0
        state_due = bool(self._state_every) and self._step % self._state_every == 0
        publisher = self.pose_publisher
        pose_due = publisher is not None and publisher.due(time_ns)
        if trail_due or state_due or pose_due:
            # mj_step leaves the link poses of the step's start; the samples are of its end.
            mujoco.mj_kinematics(self.model, self.data)
        if trail_due:
            x, y, _ = self.pose()
            self.trail.append((x, y))
            self._near = self._near_obstacle(x, y)
        if state_due:
            self._keep_state()
        if pose_due:
            if publisher.params.publishes_model_pose:
                publisher.publish(time_ns, *self.pose())
            else:
                publisher.skip(time_ns)

    def _near_obstacle(self, x: float, y: float) -> bool:
        if not len(self._obstacles):
            return False
        # Where the obstacles are now: a non-static one (in a world run unguarded) may move.
        xy = self.data.geom_xpos[self._obstacles, :2]
        d = np.hypot(xy[:, 0] - x, xy[:, 1] - y)
        return bool(np.any(d < self._reach))

    def _check_contacts(self) -> None:
        """Record rover–obstacle touches of this step (a pair's new touch needs a gap first)."""
        data = self.data
        geoms = data.contact.geom[: data.ncon]
        roles = self._role[geoms]
        hits = np.flatnonzero(roles[:, 0] + roles[:, 1] == 3)
        if not hits.size:
            return
        self._contact_steps += 1
        step = self._step
        for i in hits.tolist():
            a, b = geoms[i].tolist()
            key = (a, b) if roles[i, 0] == 1 else (b, a)
            last = self._last_touch.get(key)
            self._last_touch[key] = step
            if last is None or step - last > self._gap_steps:
                contact = data.contact[i]
                self._contacts.append(Contact(
                    self.time_s, self._geom_owner[key[1]], self._geom_owner[key[0]],
                    tuple(float(v) for v in contact.pos), float(max(0.0, -contact.dist))))

    @property
    def contact_time_s(self) -> float:
        """Total time any rover part touched any obstacle (s)."""
        return self._contact_steps * self.options.timestep_s

    def model_transform(self) -> Transform:
        """World pose of the model frame (the rover's reference point on the ground)."""
        body = self._canonical_body
        canonical = Transform(self.data.xmat[body].reshape(3, 3).copy(), self.data.xpos[body].copy())
        return canonical @ self._model_in_canonical

    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, yaw_rad)`` of the model origin (the wheel-axle midpoint on the ground)."""
        t = self.model_transform()
        return float(t.translation[0]), float(t.translation[1]), _yaw(t.rotation)

    def published_pose(self) -> PoseSample | None:
        """The last pose PosePublisher published on ``/model/<rover>/pose`` (None before the first)."""
        return None if self.pose_publisher is None else self.pose_publisher.latest

    def contacts(self) -> tuple[Contact, ...]:
        """Every rover–obstacle touch that started so far (one entry per link–obstacle onset)."""
        return tuple(self._contacts)

    def render(self, width: int = 640, height: int = 480, trail: bool = True) -> NDArray[np.uint8]:
        """An RGB frame ``(height, width, 3)`` of the whole map from above, with the rover's trail."""
        if self._renderer is None or self._renderer.size != (width, height):
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = MapCamera(self.model, width, height, self.world)
        return self._renderer.frame(self.data, self.trail if trail else [])

    def qpos_at(self, link_poses: Mapping[str, Transform]) -> NDArray[np.float64]:
        """Joint positions (``(nq,)``) that put the rover's links at ``link_poses`` (world poses
        by link name, e.g. recorded in another engine); the other models keep their rest
        positions. The free joint takes its link's pose; a hinge its angle, a slide its
        displacement and a ball joint its rotation, each from its link's pose relative to its
        parent link's, against the SDF's rest pose."""
        model, qpos = self.model, self.model.qpos0.copy()
        prefix = f"{self.rover.name}/"
        link_of_body = {body: link for (m, link), body in self.built.body_of_link.items() if m == self.rover.name}
        missing = sorted(set(link_of_body.values()) - set(link_poses))
        if missing:
            raise ValueError(f"qpos_at: no pose for link(s) {', '.join(missing)} of '{self.rover.name}'")
        for j in range(model.njnt):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
            if not name.startswith(prefix):
                continue
            body = model.jnt_bodyid[j]
            child = link_of_body[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)]
            adr, kind, current = model.jnt_qposadr[j], model.jnt_type[j], link_poses[child]
            if kind == mujoco.mjtJoint.mjJNT_FREE:
                qpos[adr:adr + 3] = current.translation
                qpos[adr + 3:adr + 7] = current.quaternion_wxyz()
                continue
            parent = link_of_body[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.body_parentid[body])]
            links = self.rover.links
            rest = links[parent].pose.inverse() @ links[child].pose
            delta = rest.inverse() @ link_poses[parent].inverse() @ current  # the joint's motion
            axis = model.jnt_axis[j]
            if kind == mujoco.mjtJoint.mjJNT_HINGE:
                r = delta.rotation
                sine = 0.5 * float(axis @ [r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
                qpos[adr] = math.atan2(sine, 0.5 * (np.trace(r) - 1.0))
            elif kind == mujoco.mjtJoint.mjJNT_SLIDE:
                qpos[adr] = float(axis @ delta.translation)
            else:  # ball
                qpos[adr:adr + 4] = delta.quaternion_wxyz()
        return qpos

    def render_state(self, qpos: NDArray[np.float64], trail: list[tuple[float, float]],
                     width: int = 640, height: int = 480) -> NDArray[np.uint8]:
        """A frame of the map with the rover at joint positions ``qpos`` (from :attr:`states`)."""
        if self._renderer is None or self._renderer.size != (width, height):
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = MapCamera(self.model, width, height, self.world)
        if self._scratch is None:
            self._scratch = mujoco.MjData(self.model)
        self._scratch.qpos[:] = qpos
        mujoco.mj_forward(self.model, self._scratch)
        return self._renderer.frame(self._scratch, trail)

    def close(self) -> None:
        """Free the renderer's GL context (the physics needs no cleanup)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def scenario(self):  # noqa: ANN201 - marsnav.env.Scenario
        """The scenario this world describes (rover start, target, boulders)."""
        return scenario_from_world(self.world)


def load_world(path: str | os.PathLike[str], options: PhysicsOptions = DEFAULT_PHYSICS) -> Simulation:
    """Read an SDF world file and build its simulation."""
    return Simulation(read_world(Path(path)), options)


def load_world_text(text: str, source: str = "<world>", options: PhysicsOptions = DEFAULT_PHYSICS) -> Simulation:
    """Build the simulation of SDF text held in memory (``source`` names it in errors)."""
    return Simulation(parse_world(text, source), options)
