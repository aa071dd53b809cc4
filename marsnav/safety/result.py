"""What a filter call reports besides the safe velocity."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

STATUS_NOMINAL = "nominal"
"""The nominal velocity satisfied every constraint and came back bit for bit."""
STATUS_CORRECTED = "corrected"
"""The nominal violated a constraint; the QP's minimiser was returned."""
STATUS_RECOVERY = "recovery"
"""The rover was outside the safe set (some ``h < 0``); a restoring velocity was returned."""
STATUS_FAILED = "failed"
"""Prefix of a back end's failure (e.g. ``"failed: osqp maximum iterations reached"``); the
velocity is then ``0``, which satisfies every constraint inside the safe set."""


class SolverError(RuntimeError):
    """A QP back end did not solve a problem that is feasible by construction."""


@dataclass(frozen=True)
class FilterResult:
    """One filter call, for one problem (leading shape ``()``) or a batch (``(N,)``).

    Rows are ordered boulders first, then the walls ``x_min, x_max, y_min, y_max``
    (:func:`marsnav.safety.constraint_labels`).
    """

    velocity: NDArray[np.float64]
    """The safe velocity ``w*`` (m/s), shape ``(..., 2)``."""
    nominal: NDArray[np.float64]
    """The velocity that was asked for (m/s), shape ``(..., 2)``."""
    active: NDArray[np.bool_]
    """Constraints tight at ``w*`` that shaped it (``(..., k + 4)``); all ``False`` when the nominal
    passed unchanged. In recovery the violated barriers are marked too."""
    barrier: NDArray[np.float64]
    """Barrier values ``h`` at the position (m² for boulders, m for walls), ``(..., k + 4)``."""
    outside_safe_set: NDArray[np.bool_]
    """True where some barrier was negative at the start, shape ``(...)``."""
    status: NDArray[np.str_]
    """Per problem: ``nominal``, ``corrected``, ``recovery`` or ``failed: …`` (shape ``(...)``)."""

    @property
    def correction_norm(self) -> NDArray[np.float64]:
        """``‖w* − w_nom‖`` in m/s, shape ``(...)``."""
        d = self.velocity - self.nominal
        return np.hypot(d[..., 0], d[..., 1])

    @property
    def intervened(self) -> NDArray[np.bool_]:
        """True where the filter changed the nominal velocity (what ``info["filter_active"]`` says)."""
        return np.any(self.velocity != self.nominal, axis=-1)

    @property
    def ok(self) -> NDArray[np.bool_]:
        """False where a back end failed."""
        return np.char.find(self.status.astype(str), STATUS_FAILED) != 0
