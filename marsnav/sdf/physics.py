"""The world's ``<gravity>``, ``<physics><max_step_size>`` and moving links' inertia, checked
before anything steps.

All are read as written (the DART engine steps by the world's step, as Gazebo does), so a
hand-edited number reaches the engine unless it is refused here: a step of 1e-9 s is a
billion native steps per control period (the process hangs), a 10 s step cannot land on the
1 s control period, gravity pointing sideways or a thousand times Earth's is a world the
controller and the calibration were never built for, and a 1e-9 kg link makes DART's
constraint matrix so ill-conditioned that one of its assertions aborts the whole process.
:func:`check_physics` names the element and the bound; ``native/dart_plant`` refuses the same
step and mass bounds for callers that skip it.
"""

from __future__ import annotations

import math

import numpy as np

from marsnav.sdf.schema import SdfError, World

MIN_STEP_S = 1e-4
"""Smallest ``<max_step_size>`` (s). DART's cost per step is fixed (the same contacts and
constraint rows whatever the step), about 0.2 ms here: at 0.1 ms an episode already runs at
about half real time (10 000 steps per 1 Hz cycle); below it a run takes hours, and 1e-9 s never
ends. ``native/dart_plant`` (``kMinStepS``) holds the same bound."""
MAX_STEP_S = 0.01
"""Largest ``<max_step_size>`` (s). DiffDrive's limiter ramps from rest to 10°/s in 0.1 s, which
a 10 ms step resolves in ten steps; longer steps skip the ramps the controller's limits assume
and let a 0.5 m/s rover advance 5 mm per step into a contact. ``native/dart_plant``
(``kMaxStepS``) holds the same bound."""
WHOLE_STEP_TOLERANCE = 1e-6
"""A duration is a whole number of steps when it is within this many steps of one (text such as
``0.004`` is not exactly representable, so ``1.0 / 0.004`` is 249.99999999999997)."""

MIN_GRAVITY_M_S2 = 1.0
"""Smallest gravity (m/s²). The tyres' traction is ``μ·g`` per unit mass (μ = 1, the SDF's
default): below 1 m/s² it is less than DiffDrive's 1 m/s² acceleration limit, so every start
and stop slips and the rover no longer executes the commanded twist. The Moon (1.62) and Mars
(3.73, the shipped worlds) are above it."""
MAX_GRAVITY_M_S2 = 25.0
"""Largest gravity (m/s²), about 2.5 g (Jupiter's 24.8). MuJoCo's wheel servo
(``PhysicsOptions.wheel_max_torque_n_m``, 20 N·m) stays above a wheel's traction up to about
35 m/s², so that driving stays traction-limited as under Gazebo's unlimited velocity command;
25 keeps a margin. Earth (9.81) is well inside."""
MIN_LINK_MASS_KG = 1e-3
"""Smallest mass of a link that moves (kg; ``kMinLinkMassKg`` in ``native/dart_plant``). A
1e-9 kg caster makes DART's LCP matrix hold 4e10 beside 1 on its diagonal, and Debian's DART
aborts the process on the asymmetry rounding leaves in it (``BoxedLcpConstraintSolver``'s
``isSymmetric`` assertion); 1e-6 kg still ran. A gram is a thousand times above that and far
below any part of a rover."""
MIN_LINK_INERTIA_KG_M2 = 1e-6
"""Smallest principal moment of inertia of a link that moves (kg·m²): a 1 g ball of 5 cm
radius; the same ill-conditioning as :data:`MIN_LINK_MASS_KG`, for rotations."""
GRAVITY_TILT_TOLERANCE = 1e-6
"""Largest horizontal share of gravity (``‖g_xy‖ / ‖g‖``): the ground plane is horizontal, so
sideways gravity is a slope the rover would roll down while the controller holds it still."""


def step_count(seconds: float, step_s: float) -> int | None:
    """``seconds`` as a whole, non-negative number of ``step_s`` steps, or ``None`` (negative,
    not finite, or not within :data:`WHOLE_STEP_TOLERANCE` of a whole number)."""
    exact = seconds / step_s
    if not math.isfinite(exact) or exact < 0:
        return None
    whole = round(exact)
    return whole if abs(exact - whole) <= WHOLE_STEP_TOLERANCE else None


def check_physics(world: World, control_period_s: float) -> None:
    """Refuse a world whose gravity or physics step the controller cannot run (module docstring):
    :class:`SdfError` naming the element, the value and the bound."""
    where = f"{world.source}: <world name='{world.name}'>"
    g = np.asarray(world.gravity, dtype=np.float64)
    magnitude = float(np.linalg.norm(g))
    if not (MIN_GRAVITY_M_S2 <= magnitude <= MAX_GRAVITY_M_S2):
        raise SdfError(f"{where}/<gravity>: {magnitude:g} m/s² is outside [{MIN_GRAVITY_M_S2:g}, "
                       f"{MAX_GRAVITY_M_S2:g}] m/s² (Mars 3.73, Earth 9.81); the rover's traction and "
                       "the physics' calibration hold only there")
    if g[2] >= 0 or float(np.hypot(g[0], g[1])) > GRAVITY_TILT_TOLERANCE * magnitude:
        raise SdfError(f"{where}/<gravity>: {' '.join(f'{v:g}' for v in g)} does not point straight "
                       "down (-z); the ground plane is horizontal, so write it as 0 0 -g")
    step = world.max_step_size_s
    if not (MIN_STEP_S <= step <= MAX_STEP_S):
        raise SdfError(f"{where}/<physics>/<max_step_size>: {step:g} s is outside [{MIN_STEP_S:g}, "
                       f"{MAX_STEP_S:g}] s: a smaller step makes a run take hours (each step costs the "
                       "same), a larger one skips DiffDrive's ramps; the shipped worlds use 0.004")
    if step_count(control_period_s, step) is None:
        raise SdfError(f"{where}/<physics>/<max_step_size>: {step:g} s does not divide the control period "
                       f"env.dt_s = {control_period_s:g} s into whole steps, so the physics cannot stop "
                       "at each control cycle; choose a step that divides it (0.004 divides 1 s)")
    for model in world.models.values():
        if model.static:
            continue
        for link in model.links.values():
            inertial = link.inertial
            moment = float(np.linalg.eigvalsh(inertial.inertia)[0])
            if inertial.mass < MIN_LINK_MASS_KG or moment < MIN_LINK_INERTIA_KG_M2:
                raise SdfError(f"{world.source}: <model name='{model.name}'>/<link name='{link.name}'>/"
                               f"<inertial>: mass {inertial.mass:g} kg, smallest principal moment "
                               f"{moment:g} kg·m²; a moving link needs at least {MIN_LINK_MASS_KG:g} kg and "
                               f"{MIN_LINK_INERTIA_KG_M2:g} kg·m², or the physics solver breaks down")
