"""The deployment filter: what the physical rover must guard, and the margin for how it moves.

The training env moves the reference point by exactly ``w·Δt``. The deployed rover (DESIGN.md
§4, §5) does not:

1. **Footprint.** The assignment's clearance protects the reference point (the axle midpoint
   the pose publisher reports). The chassis reaches the footprint circumradius
   ``ρ = marsnav.sdf.rover_spec.footprint().circumradius_m`` (1.58 m, the chassis nose corners)
   from it, in any heading, so a disk of radius ``r_boulder + ρ`` around a boulder centre that
   the reference point never enters keeps every part of the rover off the boulder — also while
   it turns in place, which sweeps exactly that circle.
2. **Heading error.** The rover drives along its heading, which is within ``ε`` (1°, the
   heading controller's alignment tolerance) of the commanded direction. A step of length
   ``ℓ = ‖w‖Δt ≤ vΔt`` then ends ``2ℓ·sin(ε/2) ≤ ℓ·ε ≤ v·Δt·ε`` from where the filter planned
   (8.7 mm per step at 1°).
3. **Pose error.** The filter sees a measured pose within ``δ`` of the true one. PosePublisher
   reports the simulator's model pose, so ``δ`` budgets what separates the pose the filter used
   from the pose the command acts on: wheel slip in the turn-in-place phase and contact jitter.
   :data:`DEFAULT_POSE_ERROR_M` = 5 cm (a tenth of a step).
4. **Between samples.** Physical contacts are continuous, not 1 Hz samples. The planned chord of
   length ``≤ vΔt`` between two points outside a disk of radius ``R`` comes at most
   ``R − √(R² − (vΔt/2)²)`` closer to its centre (1.2 cm for ``R = 2.58 m``).

Hence the guarded radius ``R_g = r_boulder + ρ + δ + v·Δt·ε + sag``: by the triangle inequality
the true path stays at least ``r_boulder + ρ`` from every boulder centre whenever the measured
pose is in the safe set (machine-checked in ``tests/test_safety_proofs.py``). If noise ever puts
the measured pose inside, the filter's recovery drives straight out at full speed ``v`` — 0.5 m
per step, far more than the ``2δ + v·Δt·ε`` the noise can take back — so violations cannot
accumulate.

**Walls.** The assignment ends the episode when the reference point leaves the map, and the map
has no walls for the chassis to hit, so the wall margin only absorbs the motion and pose errors:
``m = δ + v·Δt·ε`` (no sag: a chord between two points of a half-plane stays in it). Guarding the
whole footprint (1.58 m) would put legal start positions, 1 m from the edge, outside the safe
set, and protect against nothing the assignment counts.

**Passability.** Boulders are more than 6.8 m apart centre to centre and the target centre and
the start are more than 6.8 m from every boulder; with the defaults ``R_g ≈ 2.65 m`` leaves gaps
of more than 1.5 m between guarded disks and keeps the start and the target well outside them.
:func:`deployment_filter` refuses a margin that would close every gap.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from marsnav.safety.cbf_filter import DEFAULT_GAMMA, CBFFilter

HEADING_TOLERANCE_RAD = math.radians(1.0)
"""``ε``: the heading controller drives only once aligned within 1° (DESIGN.md §4)."""
DEFAULT_POSE_ERROR_M = 0.05
"""``δ``: pose error budget (m), see the module docstring."""
MIN_BOULDER_SEPARATION_M = 6.8
"""The placement rule the guarded disks must leave gaps in (centre to centre, m)."""


@dataclass(frozen=True)
class DeploymentMargin:
    """Execution-error bounds and the margins they imply (metres, seconds, radians)."""

    heading_error_rad: float
    pose_error_m: float
    speed_m_s: float
    dt_s: float
    physical_radius_m: float
    """``r_boulder + ρ``: the disk no part of the rover may enter."""

    @property
    def heading_drift_m(self) -> float:
        """``v·Δt·ε``: bound on the end-point error of one step from the heading error."""
        return self.speed_m_s * self.dt_s * self.heading_error_rad

    @property
    def chord_sag_m(self) -> float:
        """How much closer than its end points one step's chord can pass to a boulder centre."""
        half = 0.5 * self.speed_m_s * self.dt_s
        r = self.physical_radius_m
        return r - math.sqrt(r * r - half * half) if r > half else r

    @property
    def boulder_margin_m(self) -> float:
        """``δ + v·Δt·ε + sag``: added to the physical radius to get the guarded radius."""
        return self.pose_error_m + self.heading_drift_m + self.chord_sag_m

    @property
    def wall_margin_m(self) -> float:
        """``δ + v·Δt·ε``: kept from each map edge."""
        return self.pose_error_m + self.heading_drift_m

    @property
    def guarded_radius_m(self) -> float:
        return self.physical_radius_m + self.boulder_margin_m

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data.update(heading_drift_m=self.heading_drift_m, chord_sag_m=self.chord_sag_m,
                    boulder_margin_m=self.boulder_margin_m, wall_margin_m=self.wall_margin_m,
                    guarded_radius_m=self.guarded_radius_m)
        return data


def footprint_radius_m() -> float:
    """The rover's footprint circumradius around its reference point (1.58 m)."""
    from marsnav.sdf.rover_spec import footprint

    return footprint().circumradius_m


def deployment_margin(boulder_radius_m: float = 1.0, footprint_m: float | None = None,
                      heading_error_rad: float = HEADING_TOLERANCE_RAD,
                      pose_error_m: float = DEFAULT_POSE_ERROR_M, speed_m_s: float = 0.5,
                      dt_s: float = 1.0) -> DeploymentMargin:
    """The margins for a rover of footprint circumradius ``footprint_m`` (default: the SDF rover's)."""
    for name, value in (("boulder_radius_m", boulder_radius_m), ("heading_error_rad", heading_error_rad),
                        ("pose_error_m", pose_error_m)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"deployment_margin: {name} must be a finite number >= 0, got {value!r}")
    if not heading_error_rad < math.pi / 2:
        raise ValueError(f"deployment_margin: heading_error_rad={heading_error_rad} is not a small "
                         "angle; the heading controller aligns within 1 deg (0.01745 rad)")
    footprint_m = footprint_radius_m() if footprint_m is None else footprint_m
    if not (math.isfinite(footprint_m) and footprint_m >= 0):
        raise ValueError(f"deployment_margin: footprint_m must be a finite number >= 0, got {footprint_m!r}")
    return DeploymentMargin(heading_error_rad=heading_error_rad, pose_error_m=pose_error_m,
                            speed_m_s=speed_m_s, dt_s=dt_s,
                            physical_radius_m=boulder_radius_m + footprint_m)


def deployment_filter(boulder_radius_m: float = 1.0, footprint_m: float | None = None,
                      heading_error_rad: float = HEADING_TOLERANCE_RAD,
                      pose_error_m: float = DEFAULT_POSE_ERROR_M, speed_m_s: float = 0.5,
                      dt_s: float = 1.0, map_size_m: float = 25.0, gamma: float = DEFAULT_GAMMA,
                      solver: str = "exact",
                      min_boulder_separation_m: float = MIN_BOULDER_SEPARATION_M) -> CBFFilter:
    """The filter for the physical rover: guards ``r_boulder + footprint + margin`` (≈ 2.65 m).

    Its ``to_dict()`` is plain :class:`CBFFilter` kwargs (``clearance_m`` = footprint + margin),
    which is what a policy trained for deployment stores in its metadata.

    Raises:
        ValueError: if the guarded disks of two boulders ``min_boulder_separation_m`` apart
            would touch (no gap left to drive through); lower the pose error budget.
    """
    margin = deployment_margin(boulder_radius_m, footprint_m, heading_error_rad, pose_error_m,
                               speed_m_s, dt_s)
    if 2 * margin.guarded_radius_m >= min_boulder_separation_m:
        raise ValueError(
            f"deployment guarded radius {margin.guarded_radius_m:.3f} m closes the gap between "
            f"boulders {min_boulder_separation_m} m apart; lower pose_error_m or heading_error_rad")
    return CBFFilter(boulder_radius_m=boulder_radius_m,
                     clearance_m=margin.guarded_radius_m - boulder_radius_m, gamma=gamma,
                     wall_margin_m=margin.wall_margin_m, map_size_m=map_size_m, dt_s=dt_s,
                     speed_m_s=speed_m_s, solver=solver)
