"""The deployment margin: what the physical rover must guard beyond its footprint, and why.

The training env moves the reference point by exactly ``w·Δt``. The deployed rover does not:

1. **Footprint.** The assignment's clearance protects the reference point (the axle midpoint
   the pose publisher reports). The chassis reaches the footprint circumradius ``ρ`` from it in
   any heading, so a disk of radius ``r_boulder + ρ`` (the *physical radius*) around a boulder
   centre that the reference point never enters keeps every part of the rover off the boulder,
   also while it turns in place, which sweeps exactly that circle.
2. **Heading error** ``ε``. Under the assignment's execution rule the rover drives along its
   heading, within ``ε`` (the alignment tolerance) of the commanded direction. A step of length
   ``ℓ ≤ vΔt`` then ends ``2ℓ·sin(ε/2) ≤ v·Δt·ε`` from where the filter planned. Under certified
   execution the executed displacement itself satisfies every CBF row, so ``ε = 0``.
3. **Pose error** ``δ``. The filter sees a measured pose within ``δ`` of the true one: wheel slip
   in the turn-in-place phase, contact jitter, the executed path's small deviation from its
   chord.
4. **Between samples.** Contacts are continuous, not 1 Hz samples. A chord of length ``≤ vΔt``
   between two points outside a disk of radius ``R`` comes at most ``R − √(R² − (vΔt/2)²)``
   closer to its centre.

Hence the guarded radius ``R_g = r_boulder + ρ + δ + v·Δt·ε + sag``: by the triangle inequality
the true path stays at least ``r_boulder + ρ`` from every boulder centre whenever the measured
pose is in the safe set (machine-checked in ``tests/test_safety_proofs.py``). If noise ever puts
the measured pose inside, the filter's recovery drives straight out at full speed ``v``, far more
per step than the ``2δ + v·Δt·ε`` the noise can take back, so violations cannot accumulate.

**Walls.** The assignment ends the episode when the reference point leaves the map, and the map
has no walls for the chassis to hit, so the wall margin only absorbs the motion and pose errors:
``m = δ + v·Δt·ε`` (no sag: a chord between two points of a half-plane stays in it).

The numbers come from the system configuration (:mod:`marsnav.system.derived`); this module is
the math only.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class DeploymentMargin:
    """Execution-error bounds and the margins they imply (metres, seconds, radians)."""

    physical_radius_m: float
    """``r_boulder + ρ``: the disk no part of the rover may enter."""
    heading_error_rad: float
    """``ε``: 0 under certified execution."""
    pose_error_m: float
    """``δ``."""
    step_m: float
    """``v·Δt``: the longest displacement of one control cycle."""

    def __post_init__(self) -> None:
        for name in ("physical_radius_m", "heading_error_rad", "pose_error_m", "step_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"DeploymentMargin.{name} must be a finite number >= 0, got {value!r}")
        if not self.heading_error_rad < math.pi / 2:
            raise ValueError(f"DeploymentMargin.heading_error_rad={self.heading_error_rad} is not a "
                             "small angle (radians)")

    @property
    def heading_drift_m(self) -> float:
        """``v·Δt·ε``: bound on the end-point error of one step from the heading error."""
        return self.step_m * self.heading_error_rad

    @property
    def chord_sag_m(self) -> float:
        """How much closer than its end points one step's chord can pass to a boulder centre."""
        half = 0.5 * self.step_m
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
