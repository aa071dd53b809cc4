"""The SDF world in Gazebo Fortress's own physics layer: ign-physics5 with the dartsim plugin.

>>> sim = load_dart_world("sdf/mars_world.sdf")   # doctest: +SKIP
>>> sim.apply(0.5, 0.0); sim.advance(1.0)         # doctest: +SKIP
>>> sim.pose()                                    # doctest: +SKIP
(x_m, y_m, yaw_rad)

:func:`load_dart_world_text` builds SDF text held in memory. The physics runs in
``libmarsnav_dart.so`` (``native/dart_plant``), a small C++ library with a C ABI, loaded here
through ctypes on first use: importing this module loads no native code of its own. The library
reads the world with sdformat12, builds it with ``ConstructSdfWorld`` and steps it as Gazebo
Fortress does: DiffDrive's wheel speeds (``gz::math::SpeedLimiter`` on the held command) go to
the wheel joints through ``SetJointVelocityCommandFeature`` before every ``ForwardStep``; the
pose is the rover's model frame (what PosePublisher publishes); rover–obstacle contacts are read
from DART's collision result of each step (the list ``GetContactsFromLastStepFeature`` hands
Gazebo's contact sensors), against every collision shape of every other model but the ground
planes, whatever its name. The DiffDrive parameters are read here, by the same
:meth:`DiffDriveParams.from_plugin` the MuJoCo back end uses, and passed to the library.

The world is configured as Gazebo Fortress configures it: dartsim's defaults (ODE collision
detector, Dantzig LCP solver), unless the world's ``<physics><dart>`` names others
(``collision_detector``, ``solver``), at the world's ``<max_step_size>``
(``native/dart_plant/README.md`` says why each, and what is faster but not Gazebo's).

The public interface is :class:`marsnav.sim.simulation.Simulation`'s (``apply``, ``advance``,
``pose``, ``contacts``, ``contact_time_s``, ``trail``, ``time_s``, ``close``, ``scenario``,
``record_states``, ``states``, ``render_state``, ``render``), with the same faults: a diverging
state is :class:`~marsnav.sim.faults.PhysicsDivergence`, any other failure of the engine
:class:`~marsnav.sim.faults.PhysicsFault`. :meth:`DartPlant.advance` steps in chunks of
:data:`CHUNK_STEPS`, so that a signal (SIGTERM, Ctrl-C) is handled between two native calls,
within tens of milliseconds, whatever the duration asked for. Frames are drawn by MuJoCo's
renderer: the MuJoCo model of the same world (:meth:`Simulation.qpos_at`) placed at the link
poses DART recorded, so a DART episode's video is the MuJoCo episode's, with DART's motion. A
handle is not thread-safe; separate handles run in parallel (the library releases the GIL while
it steps).

The library is (:func:`marsnav.resources.dart_library`) ``$MARSNAV_DART_LIBRARY``, else the
installed package's ``marsnav/_native/libmarsnav_dart.so`` (a wheel's build compiles it from
``native/dart_plant`` where Debian's ign-physics5 and sdformat12 are installed, and leaves it out
where they are not), else ``native/dart_plant/build/libmarsnav_dart.so`` in the checkout marsnav
is an editable install of (``make dart``); the dartsim plugin is ``$MARSNAV_DART_PLUGIN``, else
the file Gazebo Fortress loads (``<ign-physics engine dir>/libignition-physics-dartsim-plugin.so``).
Without them, :class:`DartUnavailable` says what to install and build; there is no fallback to
MuJoCo.
"""

from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from marsnav import resources
from marsnav.sdf.frames import Transform, rotation_quat
from marsnav.sdf.plugins import DiffDriveParams, SpeedLimits, driven_model
from marsnav.sdf.reader import SdfError, World, parse_world, read_world
from marsnav.sdf.world import scenario_from_world
from marsnav.sim.contact import Contact
from marsnav.sim.faults import PhysicsDivergence, PhysicsFault
from marsnav.sim.timestep import whole_steps

LIBRARY_ENV = "MARSNAV_DART_LIBRARY"
PLUGIN_ENV = "MARSNAV_DART_PLUGIN"
REPO_ROOT = resources.source_checkout()
"""The checkout marsnav is an editable install of (``None`` for an installed wheel)."""
BUILT_LIBRARY = resources.checkout_dart_library()
"""Where ``make dart`` builds the library in that checkout (``None`` for an installed wheel)."""
PACKAGED_LIBRARY = resources.packaged_dart_library()
"""Where an installed wheel holds the library (absent from a checkout, and from a wheel built
without the Debian packages)."""
DEBIAN_PACKAGES = resources.DART_DEBIAN_PACKAGES
BUILD_COMMAND = ("cmake -S native/dart_plant -B native/dart_plant/build -DCMAKE_BUILD_TYPE=Release"
                 " && cmake --build native/dart_plant/build -j")
ABI_VERSION = 3
"""Must equal ``MARSNAV_DART_ABI_VERSION`` in ``native/dart_plant/include/marsnav_dart.h``."""
CHUNK_STEPS = 250
"""Steps per native call of :meth:`DartPlant.advance`. A step costs about 0.2 ms here whatever
its length, so a chunk returns to Python within about 50 ms, where a pending signal handler runs
(Python runs them between bytecodes, never inside a ctypes call): ``marsnav sim --physics dart``
ends promptly on SIGTERM. One call per step would cost about 1 µs each, a chunk nothing."""


class DartUnavailable(OSError, RuntimeError):
    """The DART back end cannot run here: library not built, or the dartsim plugin missing.

    An ``OSError`` (a file of the installation is missing), so every command reports it as one
    line naming the packages and ``make dart``, never as an unexpected failure."""


# --- the C ABI (marsnav_dart.h) -------------------------------------------------------------------

_OK, _EINVAL, _EWORLD, _EENGINE, _EPHYSICS, _EDIVERGED = range(6)
_ERRORS: dict[int, type[Exception]] = {_EINVAL: ValueError, _EWORLD: SdfError, _EENGINE: DartUnavailable,
                                      _EPHYSICS: PhysicsFault, _EDIVERGED: PhysicsDivergence}


class _Limits(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in (
        "min_velocity", "max_velocity", "min_acceleration", "max_acceleration", "min_jerk", "max_jerk")]

    @classmethod
    def of(cls, limits: SpeedLimits) -> _Limits:
        return cls(*(getattr(limits, name) for name, _ in cls._fields_))


class _Drive(ctypes.Structure):
    _fields_ = [("wheel_separation_m", ctypes.c_double), ("wheel_radius_m", ctypes.c_double),
                ("linear", _Limits), ("angular", _Limits)]


class _Contact(ctypes.Structure):
    _fields_ = [("time_s", ctypes.c_double), ("boulder", ctypes.c_char_p), ("link", ctypes.c_char_p),
                ("position", ctypes.c_double * 3), ("depth_m", ctypes.c_double)]


def _unavailable(reason: str) -> DartUnavailable:
    return DartUnavailable(f"the DART physics back end is unavailable: {reason}; install the Debian "
                           f"packages ({' '.join(DEBIAN_PACKAGES)}), then reinstall marsnav (its build "
                           f"compiles the library into the package) or, in a checkout, build it with "
                           f"`make dart` (from the repository root: `{BUILD_COMMAND}`; or point "
                           f"{LIBRARY_ENV} at the library)")


def library_path() -> Path:
    """Where the library is looked for, as :func:`marsnav.resources.dart_library` (what
    :func:`library` loads) looks: ``$MARSNAV_DART_LIBRARY``, else the installed package's copy if
    it has one, else the checkout's build; for an installed wheel without a copy, that missing
    copy (not a file: :func:`library` then says what to install)."""
    override = os.environ.get(LIBRARY_ENV)
    if override:
        return Path(override)
    if PACKAGED_LIBRARY.is_file() or BUILT_LIBRARY is None:
        return PACKAGED_LIBRARY
    return BUILT_LIBRARY


_library: ctypes.CDLL | None = None


def library() -> ctypes.CDLL:
    """The loaded ``libmarsnav_dart.so`` (loaded and checked on the first call)."""
    global _library
    if _library is not None:
        return _library
    try:
        path = resources.dart_library()  # $MARSNAV_DART_LIBRARY, the package's, the checkout's build
    except resources.MissingData as error:
        raise _unavailable(str(error)) from None
    where = f"{LIBRARY_ENV}={path}" if os.environ.get(LIBRARY_ENV) else str(path)
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as error:  # e.g. a runtime library of ign-physics or sdformat is missing
        raise _unavailable(f"{where} cannot be loaded ({error})") from None
    _declare(lib)
    version = lib.marsnav_dart_abi_version()
    if version != ABI_VERSION:
        raise _unavailable(f"{where} has C ABI version {version}, this wrapper needs {ABI_VERSION} "
                           "(rebuild it)")
    _library = lib
    return lib


def _declare(lib: ctypes.CDLL) -> None:
    handle, c_double, c_int, c_size_t, c_char_p = (ctypes.c_void_p, ctypes.c_double, ctypes.c_int,
                                                   ctypes.c_size_t, ctypes.c_char_p)
    doubles = ctypes.POINTER(c_double)
    names = ctypes.POINTER(c_char_p)
    signatures = {
        "abi_version": (c_int, []),
        "last_error": (c_char_p, []),
        "last_status": (c_int, []),
        "default_plugin": (c_char_p, []),
        "create": (handle, [c_char_p, c_char_p, c_char_p]),
        "create_text": (handle, [c_char_p, c_char_p, c_char_p, c_char_p]),
        "destroy": (None, [handle]),
        "set_drive": (c_int, [handle, names, c_size_t, names, c_size_t, ctypes.POINTER(_Drive)]),
        "command": (c_int, [handle, c_double, c_double]),
        "advance": (c_int, [handle, c_double]),
        "advance_steps": (c_int, [handle, ctypes.c_longlong]),
        "pose": (c_int, [handle, doubles]),
        "limited": (c_int, [handle, doubles]),
        "time": (c_double, [handle]),
        "step_size": (c_double, [handle]),
        "contact_count": (c_size_t, [handle]),
        "get_contact": (c_int, [handle, c_size_t, ctypes.POINTER(_Contact)]),
        "contact_time": (c_double, [handle]),
        "step_contacts": (c_size_t, [handle]),
        "collision_detector": (c_char_p, [handle]),
        "solver": (c_char_p, [handle]),
        "trail_count": (c_size_t, [handle]),
        "trail": (c_size_t, [handle, c_size_t, doubles, c_size_t]),
        "link_count": (c_size_t, [handle]),
        "link_name": (c_char_p, [handle, c_size_t]),
        "link_poses": (c_int, [handle, doubles]),
        "record_states": (c_int, [handle, c_double]),
        "state_count": (c_size_t, [handle]),
        "states": (c_size_t, [handle, c_size_t, doubles, c_size_t]),
    }
    for name, (restype, argtypes) in signatures.items():
        function = getattr(lib, f"marsnav_dart_{name}")
        function.restype, function.argtypes = restype, argtypes


def _raise_last(lib: ctypes.CDLL, status: int | None = None) -> None:
    status = lib.marsnav_dart_last_status() if status is None else status
    message = (lib.marsnav_dart_last_error() or b"unknown error").decode("utf-8", "replace")
    raise _ERRORS.get(status, RuntimeError)(message)


def _names(values: tuple[str, ...]) -> ctypes.Array:
    return (ctypes.c_char_p * len(values))(*(v.encode() for v in values))


# --- the native world ------------------------------------------------------------------------------

class DartPlant:
    """One native world: a thin, checked wrapper of the C ABI (no SDF reading of its own).

    Args:
        path: the SDF world file (sdformat12 reads it; its errors come back as :class:`SdfError`);
            with ``text``, only the name of the world in error messages.
        rover: the model whose pose is reported and whose collisions count for contacts (with
            every collision shape of every other model but the ground planes).
        plugin: the dartsim plugin file; ``None``: ``$MARSNAV_DART_PLUGIN``, else Gazebo's default.
        text: SDF text to build instead of reading ``path``.
    """

    def __init__(self, path: str | os.PathLike[str], rover: str, plugin: str | None = None,
                 text: str | None = None) -> None:
        self._lib = lib = library()
        plugin_b = None if plugin is None else os.fsencode(plugin)
        if text is None:
            handle = lib.marsnav_dart_create(os.fsencode(path), rover.encode(), plugin_b)
        else:
            handle = lib.marsnav_dart_create_text(text.encode(), os.fsencode(path), rover.encode(), plugin_b)
        if not handle:
            _raise_last(lib)
        self._handle: int | None = handle
        self.step_s: float = lib.marsnav_dart_step_size(handle)
        self.collision_detector: str = lib.marsnav_dart_collision_detector(handle).decode()
        """The collision detector in use (``ode``, dartsim's default)."""
        self.solver: str = lib.marsnav_dart_solver(handle).decode()
        """The LCP solver in use (``DantzigBoxedLcpSolver``, dartsim's default)."""
        self.link_names: tuple[str, ...] = tuple(
            lib.marsnav_dart_link_name(handle, i).decode() for i in range(lib.marsnav_dart_link_count(handle)))
        """The rover's links, in the order of :meth:`link_poses` and of the recorded states."""

    def _h(self) -> int:
        if self._handle is None:
            raise RuntimeError("this DART world is closed")
        return self._handle

    def _check(self, status: int) -> None:
        if status != _OK:
            _raise_last(self._lib, status)

    def set_drive(self, params: DiffDriveParams) -> None:
        drive = _Drive(params.wheel_separation_m, params.wheel_radius_m,
                       _Limits.of(params.linear), _Limits.of(params.angular))
        left, right = _names(params.left_joints), _names(params.right_joints)
        self._check(self._lib.marsnav_dart_set_drive(self._h(), left, len(params.left_joints), right,
                                                     len(params.right_joints), ctypes.byref(drive)))

    def command(self, linear_m_s: float, angular_rad_s: float) -> None:
        self._check(self._lib.marsnav_dart_command(self._h(), float(linear_m_s), float(angular_rad_s)))

    def advance(self, seconds: float) -> None:
        """Run ``seconds`` of sim time (:func:`~marsnav.sim.timestep.whole_steps`: a whole number
        of steps, at most ``MAX_STEPS_PER_CALL``, else ``ValueError`` and nothing runs), in
        chunks of :data:`CHUNK_STEPS` native steps."""
        remaining = whole_steps("advance", seconds, self.step_s)
        handle = self._h()
        while remaining > 0:
            chunk = min(remaining, CHUNK_STEPS)
            self._check(self._lib.marsnav_dart_advance_steps(handle, chunk))
            remaining -= chunk

    def pose(self) -> tuple[float, float, float]:
        out = (ctypes.c_double * 3)()
        self._check(self._lib.marsnav_dart_pose(self._h(), out))
        return float(out[0]), float(out[1]), float(out[2])

    def limited(self) -> tuple[float, float]:
        out = (ctypes.c_double * 2)()
        self._check(self._lib.marsnav_dart_limited(self._h(), out))
        return float(out[0]), float(out[1])

    def time_s(self) -> float:
        return float(self._lib.marsnav_dart_time(self._h()))

    def contact_time_s(self) -> float:
        return float(self._lib.marsnav_dart_contact_time(self._h()))

    def contacts_from(self, start: int) -> list[Contact]:
        """The contacts recorded since the first ``start``."""
        lib, handle = self._lib, self._h()
        out, item = [], _Contact()
        for i in range(start, lib.marsnav_dart_contact_count(handle)):
            self._check(lib.marsnav_dart_get_contact(handle, i, ctypes.byref(item)))
            out.append(Contact(item.time_s, item.boulder.decode(), item.link.decode(),
                               tuple(float(v) for v in item.position), float(item.depth_m)))
        return out

    def step_contacts(self) -> int:
        """Every contact point DART found in the last step (wheels on the ground included)."""
        return int(self._lib.marsnav_dart_step_contacts(self._h()))

    def link_poses(self) -> NDArray[np.float64]:
        """World pose of every rover link, ``(links, 7)``: ``x, y, z`` (m), ``qw, qx, qy, qz``."""
        out = np.empty((len(self.link_names), 7))
        self._check(self._lib.marsnav_dart_link_poses(self._h(), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double))))
        return out

    def record_states(self, period_s: float) -> None:
        """Keep a state every ``period_s`` of sim time from now on (and now)."""
        self._check(self._lib.marsnav_dart_record_states(self._h(), float(period_s)))

    def states_from(self, start: int) -> NDArray[np.float64]:
        """The states recorded since the first ``start``, ``(n, 2 + 7·links)``: time (s), trail
        length, then the link poses as :meth:`link_poses` gives them."""
        lib, handle = self._lib, self._h()
        width = 2 + 7 * len(self.link_names)
        count = lib.marsnav_dart_state_count(handle) - start
        out = np.empty((max(count, 0), width))
        if count > 0:
            got = lib.marsnav_dart_states(handle, start, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), count)
            out = out[:got]
        return out

    def trail_from(self, start: int) -> list[tuple[float, float]]:
        """The trail points recorded since the first ``start``."""
        lib, handle = self._lib, self._h()
        count = lib.marsnav_dart_trail_count(handle) - start
        if count <= 0:
            return []
        buffer = (ctypes.c_double * (2 * count))()
        got = lib.marsnav_dart_trail(handle, start, buffer, count)
        return [(buffer[2 * i], buffer[2 * i + 1]) for i in range(got)]

    def close(self) -> None:
        if self._handle is not None:
            self._lib.marsnav_dart_destroy(self._handle)
            self._handle = None

    def __del__(self, _finalizing=sys.is_finalizing) -> None:  # bound now: at shutdown `sys` may be None
        if getattr(self, "_handle", None) is None or _finalizing():
            return  # closed, or the process is ending: its memory goes with it, no native teardown
        try:
            self.close()
        except Exception:  # a half-built object (library() raised in __init__)
            pass


# --- the Simulation interface ----------------------------------------------------------------------

def _link_transforms(names: tuple[str, ...], poses: NDArray[np.float64]) -> dict[str, Transform]:
    """``{link: world pose}`` from rows ``x, y, z, qw, qx, qy, qz``."""
    return {name: Transform(rotation_quat(p[4], p[5], p[6], p[3]), np.array(p[:3], dtype=np.float64))
            for name, p in zip(names, poses)}


class DartSimulation:
    """A world file running in ign-physics5 + dartsim; see :func:`load_dart_world`.

    Args:
        world: the world as the SDF reader parsed it (for the DiffDrive plugin and the scenario).
        plugin: the dartsim plugin file (``None``: ``$MARSNAV_DART_PLUGIN``, else Gazebo's).
        text: the SDF text ``world`` was parsed from; ``None``: the library reads the file
            ``world.source`` itself (with sdformat12, as Gazebo does).
    """

    def __init__(self, world: World, plugin: str | None = None, text: str | None = None) -> None:
        self.world = world
        self.rover = driven_model(world)
        self.drive_params = DiffDriveParams.from_plugin(self.rover.plugin("DiffDrive"))
        self._plant = DartPlant(world.source, self.rover.name, plugin, text)
        try:
            self._plant.set_drive(self.drive_params)
        except BaseException:
            self._plant.close()
            raise
        self.timestep_s = self._plant.step_s
        self.collision_detector = self._plant.collision_detector
        """The collision detector in use (``ode``: dartsim's, so Gazebo Fortress's, default)."""
        self.solver = self._plant.solver
        """The LCP solver in use (``DantzigBoxedLcpSolver``: dartsim's default)."""
        self.link_names = self._plant.link_names
        self._contacts: list[Contact] = []
        self._trail: list[tuple[float, float]] = []
        self._raw_states: list[NDArray[np.float64]] = []  # rows of states_from, kept past close()
        self._states: list[tuple[float, NDArray[np.float64], int]] = []
        self._viewer = None  # the MuJoCo Simulation of the same world, built for the first frame
        self._final: tuple[float, float, float, float, float] | None = None  # pose, time, contact time

    def _sync(self) -> None:
        if self._final is None:
            self._contacts += self._plant.contacts_from(len(self._contacts))
            self._trail += self._plant.trail_from(len(self._trail))
            self._raw_states.extend(self._plant.states_from(len(self._raw_states)))

    @property
    def time_s(self) -> float:
        """Sim time (s)."""
        return self._final[3] if self._final else self._plant.time_s()

    def apply(self, linear_m_s: float, angular_rad_s: float) -> None:
        """Publish a Twist to DiffDrive (``linear.x`` m/s, ``angular.z`` rad/s); held until the next.

        A non-finite command raises ``ValueError`` and leaves the previous command in force.
        """
        self._plant.command(linear_m_s, angular_rad_s)

    def advance(self, seconds: float) -> None:
        """Run the physics for ``seconds`` (a whole number of timesteps, at most
        ``MAX_STEPS_PER_CALL`` of them, else ``ValueError``); a diverging step raises
        :class:`PhysicsDivergence`, another engine failure :class:`PhysicsFault`."""
        self._plant.advance(seconds)

    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, yaw_rad)`` of the model origin (the wheel-axle midpoint on the ground)."""
        return self._final[:3] if self._final else self._plant.pose()

    @property
    def limited(self) -> tuple[float, float]:
        """The twist the wheels execute after DiffDrive's limiters: ``(m/s, rad/s)``."""
        return self._plant.limited()

    def step_contacts(self) -> int:
        """Every contact point DART found in the last step (wheels and caster on the ground included)."""
        return self._plant.step_contacts()

    def contacts(self) -> tuple[Contact, ...]:
        """Every rover–obstacle touch that started so far (one entry per link–obstacle onset)."""
        self._sync()
        return tuple(self._contacts)

    @property
    def contact_time_s(self) -> float:
        """Total time any rover part touched any obstacle (s)."""
        return self._final[4] if self._final else self._plant.contact_time_s()

    @property
    def trail(self) -> list[tuple[float, float]]:
        """The reference point every 0.1 s of sim time (the first at t = 0), for the video."""
        self._sync()
        return self._trail

    def link_poses(self) -> dict[str, Transform]:
        """World pose of every rover link now, by link name."""
        return _link_transforms(self.link_names, self._plant.link_poses())

    # -- video: MuJoCo's renderer, placed at DART's poses ------------------------------------------
    def record_states(self, period_s: float) -> None:
        """Keep the rover's link poses every ``period_s`` from now on (and now), so that a video can
        be rendered after the episode (:meth:`render_state`); ``period_s`` must be a positive
        multiple of the timestep (else ``ValueError``). As :meth:`Simulation.record_states`."""
        self._plant.record_states(period_s)

    @property
    def states(self) -> list[tuple[float, NDArray[np.float64], int]]:
        """``(time_s, qpos, trail length)`` samples kept by :meth:`record_states`; ``qpos`` is the
        MuJoCo model's of the same world (:meth:`Simulation.qpos_at` of DART's link poses), for
        :meth:`render_state`."""
        self._sync()
        viewer = self._viewer_sim() if len(self._states) < len(self._raw_states) else None
        for row in self._raw_states[len(self._states):]:
            poses = _link_transforms(self.link_names, row[2:].reshape(-1, 7))
            self._states.append((float(row[0]), viewer.qpos_at(poses), int(row[1])))
        return self._states

    def _viewer_sim(self):  # noqa: ANN202 - marsnav.sim.simulation.Simulation (imports MuJoCo)
        if self._viewer is None:
            from marsnav.sim.simulation import Simulation

            self._viewer = Simulation(self.world)
        return self._viewer

    def render_state(self, qpos: NDArray[np.float64], trail: list[tuple[float, float]],
                     width: int = 640, height: int = 480) -> NDArray[np.uint8]:
        """An RGB frame ``(height, width, 3)`` of the map with the rover at ``qpos`` (from
        :attr:`states`), drawn by MuJoCo's renderer."""
        return self._viewer_sim().render_state(qpos, trail, width, height)

    def render(self, width: int = 640, height: int = 480, trail: bool = True) -> NDArray[np.uint8]:
        """An RGB frame ``(height, width, 3)`` of the whole map from above with the rover where DART
        has it now, and its trail."""
        viewer = self._viewer_sim()
        return viewer.render_state(viewer.qpos_at(self.link_poses()), self.trail if trail else [], width, height)

    def scenario(self):  # noqa: ANN201 - marsnav.env.Scenario
        """The scenario this world describes (rover start, target, boulders)."""
        return scenario_from_world(self.world)

    def close(self) -> None:
        """Free the native world and the renderer; the pose, time, trail, contacts and recorded
        states stay readable (and renderable)."""
        if self._final is None:
            self._sync()
            self._final = (*self._plant.pose(), self._plant.time_s(), self._plant.contact_time_s())
            self._plant.close()
        if self._viewer is not None:
            self._viewer.close()

    def __enter__(self) -> DartSimulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def load_dart_world(path: str | os.PathLike[str], plugin: str | None = None) -> DartSimulation:
    """Read an SDF world file and build its simulation in ign-physics5 + dartsim."""
    return DartSimulation(read_world(Path(path)), plugin)


def load_dart_world_text(text: str, source: str = "<world>", plugin: str | None = None) -> DartSimulation:
    """Build the simulation of SDF text held in memory (``source`` names it in errors)."""
    return DartSimulation(parse_world(text, source), plugin, text)


def dart_available() -> bool:
    """Whether :func:`load_dart_world` can run here (the library loads; the plugin is not tried)."""
    try:
        library()
    except DartUnavailable:
        return False
    return True


__all__ = ["BUILT_LIBRARY", "CHUNK_STEPS", "Contact", "DartPlant", "DartSimulation", "DartUnavailable",
           "PACKAGED_LIBRARY", "PhysicsDivergence", "PhysicsFault", "dart_available", "library", "library_path",
           "load_dart_world", "load_dart_world_text"]
