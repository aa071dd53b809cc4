"""The CBF-QP safety filter: the velocity nearest the policy's that provably keeps the rover safe.

Math in :mod:`marsnav.safety.barriers` and docs/ARCHITECTURE.md ("Safety"). For each problem:

1. the rows ``aⱼᵀw ≥ bⱼ`` of every boulder and wall (sufficient discrete-time CBF condition);
2. a nominal velocity that satisfies every row is returned unchanged, bit for bit;
3. otherwise ``w* = argmin ‖w − w_nom‖² s.t. the rows`` (``w = 0`` is feasible inside the safe
   set, so the QP always has a solution and ``‖w*‖ ≤ ‖w_nom‖``);
4. outside the safe set (some ``h < 0``, only possible with a deployment margin, noise or a bad
   start) the filter *recovers*: see :meth:`CBFFilter.solve`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.config import no_room
from marsnav.safety import barriers, exact
from marsnav.safety.result import (
    STATUS_CORRECTED,
    STATUS_FAILED,
    STATUS_NOMINAL,
    STATUS_RECOVERY,
    FilterResult,
    SolverError,
)

FloatArray = NDArray[np.float64]

SOLVERS: tuple[str, ...] = ("exact", "osqp", "cvxpy")

NUMERICAL_MARGIN_M = 1e-8
"""The barriers sit 10 nm outside the stated radius and wall margin. Why: a rover held against
a constraint (a straight-line policy stalled between a boulder and a wall, a random policy
pushing into a wall) creeps towards it with ``h' ≥ (1 − γ)·h``: ``h`` halves each step and after
~50 steps reaches the rounding error of ``x + wΔt`` (~1e-15 m), where one rounding can read as
a hit. 10 nm is fifty times the worst drift the solver's feasibility tolerance allows at the
fixed point of that decay and physically nothing."""

MAX_NOMINAL_SPEED_FACTOR = 1e3
"""The largest nominal speed the filter takes as a velocity, in units of the rover's top speed
``v``. Why a bound: the rows multiply positions (tens of metres) by the nominal, and beyond some
1e150 m/s the products overflow (a 1e308 m/s nominal read as "feasible" came back unchanged) or
lose every digit of the answer. No policy asks for more than ``v`` (the control stack sends
``v·u``), so a nominal faster than 1000·v is a bug or a hostile input: the filter reads it as
its direction at full speed ``v``, and the answer is finite, safe and at most ``v``. Below the
bound the filter is exactly the projection (fast nominals come back bit for bit when feasible)."""

_ACTIVE_TOL = 1e-7  # m/s on normalised rows: "tight" for reporting, well above solver accuracy


class CBFFilter:
    """Discrete-time CBF-QP safety filter for the rover's velocity.

    Args:
        boulder_radius_m: boulder radius (m), ``≥ 0``.
        clearance_m: distance the rover's reference point keeps from a boulder's edge (m),
            ``≥ 0``; the guarded radius is ``R = boulder_radius_m + clearance_m``.
        gamma: CBF rate in ``(0, 1]`` (why 0.5 by default: :class:`marsnav.system.FilterConfig`).
        wall_margin_m: distance kept from each map wall (m), ``≥ 0``.
        map_size_m: side of the square map ``[0, L]²`` (m), ``> 0``.
        dt_s: time the velocity is held (s), ``> 0``; must be the env's ``Δt``.
        speed_m_s: the rover's top speed ``v`` (m/s), ``> 0``: the speed of a recovery manoeuvre.
        solver: ``"exact"`` (batched active-set enumeration in numpy, the default for training and
            campaigns), ``"osqp"`` (general QP, workspace reused and warm started) or ``"cvxpy"``
            (readable reference).

    The barriers use ``barrier_radius_m`` and ``barrier_wall_margin_m``: the stated radius and
    margin plus :data:`NUMERICAL_MARGIN_M` (10 nm), so that rounding can never turn a rover held
    at a constraint into a hit.
    """

    def __init__(self, *, boulder_radius_m: float, clearance_m: float, gamma: float,
                 wall_margin_m: float, map_size_m: float, dt_s: float, speed_m_s: float,
                 solver: str = "exact") -> None:
        def number(name: str, value: Any) -> float:
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"CBFFilter {name} must be a real number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"CBFFilter {name} must be finite, got {value!r}")
            return value

        self.boulder_radius_m = number("boulder_radius_m", boulder_radius_m)
        self.clearance_m = number("clearance_m", clearance_m)
        self.gamma = number("gamma", gamma)
        self.wall_margin_m = number("wall_margin_m", wall_margin_m)
        self.map_size_m = number("map_size_m", map_size_m)
        self.dt_s = number("dt_s", dt_s)
        self.speed_m_s = number("speed_m_s", speed_m_s)
        for name in ("boulder_radius_m", "clearance_m", "wall_margin_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"CBFFilter {name} must be >= 0 (a distance), got {getattr(self, name)}")
        for name in ("map_size_m", "dt_s", "speed_m_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"CBFFilter {name} must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"CBFFilter gamma must lie in (0, 1] (the discrete CBF condition "
                             f"h' >= (1 - gamma) h), got {self.gamma}")
        crowded = no_room(self.wall_margin_m, self.map_size_m)
        if crowded:
            raise ValueError(f"CBFFilter wall_margin_m={self.wall_margin_m} {crowded}")
        if solver not in SOLVERS:
            raise ValueError(f"CBFFilter solver must be one of {SOLVERS}, got {solver!r}")
        self.solver = solver
        self._backend = _make_backend(solver)

    # -- configuration -------------------------------------------------------------------------
    @property
    def guarded_radius_m(self) -> float:
        """``R = boulder_radius_m + clearance_m``: the disk the reference point stays out of (m)."""
        return self.boulder_radius_m + self.clearance_m

    @property
    def barrier_radius_m(self) -> float:
        """The radius the barriers actually use: ``guarded_radius_m`` + :data:`NUMERICAL_MARGIN_M`."""
        return self.guarded_radius_m + NUMERICAL_MARGIN_M

    @property
    def barrier_wall_margin_m(self) -> float:
        """The wall margin the barriers actually use: ``wall_margin_m`` + :data:`NUMERICAL_MARGIN_M`."""
        return self.wall_margin_m + NUMERICAL_MARGIN_M

    def to_dict(self) -> dict[str, Any]:
        """JSON-able constructor arguments: ``CBFFilter(**f.to_dict())`` rebuilds ``f``."""
        return {"boulder_radius_m": self.boulder_radius_m, "clearance_m": self.clearance_m,
                "gamma": self.gamma, "wall_margin_m": self.wall_margin_m,
                "map_size_m": self.map_size_m, "dt_s": self.dt_s, "speed_m_s": self.speed_m_s,
                "solver": self.solver}

    def __repr__(self) -> str:
        return "CBFFilter(" + ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items()) + ")"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, CBFFilter) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]  # mutable-looking object: equality by settings only

    # -- the math, exposed -------------------------------------------------------------------
    def barriers(self, position: ArrayLike, boulders: ArrayLike) -> FloatArray:
        """``h`` of every boulder then wall, shape ``(..., k + 4)``."""
        return barriers.barrier_values(position, boulders, self.barrier_radius_m, self.map_size_m,
                                       self.barrier_wall_margin_m)

    def constraints(self, position: ArrayLike, boulders: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The rows ``aⱼᵀw ≥ bⱼ``: ``a`` ``(..., k + 4, 2)``, ``b`` ``(..., k + 4)``."""
        return barriers.constraint_rows(position, boulders, self.barrier_radius_m, self.gamma,
                                        self.dt_s, self.map_size_m, self.barrier_wall_margin_m)

    def certified_speed(self, position: ArrayLike, boulders: ArrayLike, heading: ArrayLike) -> FloatArray:
        """The largest speed ``s ≤ v`` for which driving ``s·heading`` for ``Δt`` satisfies every
        row ``aⱼᵀ(s·ĥ) ≥ bⱼ``: the certified execution rule's speed (m/s, shape ``(N,)`` or ``()``;
        ``heading`` unit vectors of ``position``'s shape). 0 where no ``s ≥ 0`` satisfies them
        all (only possible outside the safe set)."""
        a, b = self.constraints(position, boulders)
        return barriers.largest_speed_along(a, b, np.asarray(heading, dtype=np.float64), self.speed_m_s)

    # -- filtering ---------------------------------------------------------------------------
    def filter(self, position: ArrayLike, boulders: ArrayLike, w_nom: ArrayLike) -> FloatArray:
        """The safe velocity (m/s) for one problem (``(2,)``, ``(k, 2)``, ``(2,)`` → ``(2,)``) or a
        batch (``(N, 2)``, ``(N, k, 2)``, ``(N, 2)`` → ``(N, 2)``).

        A nominal faster than :data:`MAX_NOMINAL_SPEED_FACTOR` · ``v`` is read as its direction
        at ``v`` (see there); every other one as it is.

        Raises:
            ValueError: on shapes that do not match or non-finite input.
            SolverError: if the OSQP or CVXPY back end failed on a problem (never for ``exact``).
        """
        if self.solver == "exact":
            fast = self._filter_single_fast(position, boulders, w_nom)
            if fast is not None:
                return fast
        position, boulders, w_nom, single = _validate(position, boulders, w_nom)
        w_nom = _bounded_nominal(w_nom, self.speed_m_s)
        w, code, _, todo, _, _, statuses = self._core(position, boulders, w_nom)
        if np.any(code == 3):
            bad = sorted(set(statuses[i] for i in np.flatnonzero(code[todo] == 3)))
            raise SolverError(f"the {self.solver} back end failed on {int(np.sum(code == 3))} "
                              f"problem(s) with status {bad}; use solver='exact' or report the inputs")
        return w[0] if single else w

    def solve(self, position: ArrayLike, boulders: ArrayLike, w_nom: ArrayLike) -> FilterResult:
        """Like :meth:`filter`, with the full report (:class:`FilterResult`); never raises on a
        back-end failure (that problem's status says ``failed: …`` and its velocity is ``0``).

        Outside the safe set (some ``h_j < 0``) the filter returns the velocity that restores the
        violated barriers as fast as the rover can: ``w_r = v·g``, ``g`` the unit sum of their
        unit gradients (for one violated barrier, straight away from the boulder or wall at full
        speed — the steepest ascent of ``h`` at ``‖w‖ ≤ v``), minimally corrected by the QP so
        that every barrier that still holds keeps its CBF condition. For one violated barrier
        (the only case the placement rules and the deployment margin produce) this is the limit
        of a slack with a penalty going to infinity, at ``‖w‖ ≤ v``: restoring ``h`` outranks
        the policy's wish ``w_nom``, which no longer matters. For several at once the unit sum
        of their gradients is a simple choice that raises each of them while their normals are
        less than 90° apart; if they cancel exactly, the most violated row's normal is used.
        The result is finite, ``‖w*‖ ≤ v`` and flagged ``outside_safe_set``, status
        ``recovery`` (all three solvers share this rule and differ only in the QP).
        """
        position, boulders, w_nom, single = _validate(position, boulders, w_nom)
        w_nom = _bounded_nominal(w_nom, self.speed_m_s)
        w, status, h, active = self._solve_batch(position, boulders, w_nom)
        result = FilterResult(velocity=w, nominal=w_nom.copy(), active=active, barrier=h,
                              outside_safe_set=np.any(h < 0, axis=-1), status=status)
        if single:
            result = FilterResult(*(getattr(result, f)[0] for f in
                                    ("velocity", "nominal", "active", "barrier", "outside_safe_set", "status")))
        return result

    def _filter_single_fast(self, position: ArrayLike, boulders: ArrayLike, w_nom: ArrayLike
                            ) -> FloatArray | None:
        """The plain-float path for one problem, or ``None`` to take the batched path."""
        if not (isinstance(position, np.ndarray) and isinstance(boulders, np.ndarray)
                and isinstance(w_nom, np.ndarray)):
            return None
        if (position.shape != (2,) or w_nom.shape != (2,) or boulders.ndim != 2
                or boulders.shape[1:] != (2,) or position.dtype != np.float64
                or w_nom.dtype != np.float64 or boulders.dtype != np.float64):
            return None
        px, py = position.tolist()
        wx, wy = w_nom.tolist()
        rows = boulders.tolist()
        total = px + py + wx + wy
        for c in rows:
            total += c[0] + c[1]
        if not math.isfinite(total) or wx * wx + wy * wy > (MAX_NOMINAL_SPEED_FACTOR * self.speed_m_s) ** 2:
            return None  # let the validating path name the bad value or bound the nominal
        out = exact.solve_single(px, py, rows, wx, wy, self.barrier_radius_m, self.gamma, self.dt_s,
                                 self.map_size_m, self.barrier_wall_margin_m)
        if out is None:
            return None
        if out[2] == 0:
            return w_nom.astype(np.float64, copy=True)
        return np.array(out[:2])

    def _core(self, position: FloatArray, boulders: FloatArray, w_nom: FloatArray):
        """The batched filter: ``(w, code, h, todo, a_hat, b_hat, statuses)``.

        ``code`` per problem: 0 nominal, 1 corrected, 2 recovery, 3 back-end failure; ``todo``
        are the problems sent to the QP, with their normalised rows (for the report)."""
        n, k = boulders.shape[:2]
        radius, gamma, dt_s = self.barrier_radius_m, self.gamma, self.dt_s
        # Fused rows: the same floating-point expressions as barriers.constraint_rows followed
        # by barriers.satisfies (a test checks it), without materialising the (N, k+4, 2) rows.
        x, y = position[:, 0:1], position[:, 1:2]
        p0 = x - boulders[:, :, 0]
        p1 = y - boulders[:, :, 1]
        h = np.empty((n, k + 4))
        h_b = h[:, :k]
        np.add(p0 * p0, p1 * p1, out=h_b)
        h_b -= radius * radius
        far = self.map_size_m - self.barrier_wall_margin_m
        h[:, k] = position[:, 0] - self.barrier_wall_margin_m
        h[:, k + 1] = far - position[:, 0]
        h[:, k + 2] = position[:, 1] - self.barrier_wall_margin_m
        h[:, k + 3] = far - position[:, 1]
        two_dt = 2.0 * dt_s
        w0, w1 = w_nom[:, 0:1], w_nom[:, 1:2]
        # a·w of each row; the wall rows' zero component contributes an exact ±0.
        aw = np.empty((n, k + 4))
        np.add((two_dt * p0) * w0, (two_dt * p1) * w1, out=aw[:, :k])
        aw[:, k] = dt_s * w_nom[:, 0]
        aw[:, k + 1] = -dt_s * w_nom[:, 0]
        aw[:, k + 2] = dt_s * w_nom[:, 1]
        aw[:, k + 3] = -dt_s * w_nom[:, 1]
        violated = h < 0
        outside = np.any(violated, axis=1)
        nominal_ok = np.all(aw >= -gamma * h, axis=1) & ~outside
        w = w_nom.copy()
        code = np.zeros(n, dtype=np.int8)
        todo = np.flatnonzero(~nominal_ok)
        a_hat = b_hat = None
        statuses: list[str] = []
        if todo.size:
            a_hat, b_hat = barriers.normalized_rows(position[todo], boulders[todo], radius, gamma,
                                                    dt_s, self.map_size_m, self.barrier_wall_margin_m)
            target = w_nom[todo].copy()
            rec = outside[todo]
            if np.any(rec):
                target[rec], a_hat[rec], b_hat[rec] = self._recovery(a_hat[rec], b_hat[rec],
                                                                    violated[todo][rec])
            w_todo, solved, statuses = self._backend.solve(a_hat, b_hat, target)
            w_todo[~solved] = 0.0
            w[todo] = w_todo
            code[todo] = np.where(solved, np.where(rec, 2, 1), 3)
        return w, code, h, todo, a_hat, b_hat, statuses

    def _solve_batch(self, position: FloatArray, boulders: FloatArray, w_nom: FloatArray):
        n, k = boulders.shape[:2]
        w, code, h, todo, a_hat, b_hat, statuses = self._core(position, boulders, w_nom)
        names = np.array([STATUS_NOMINAL, STATUS_CORRECTED, STATUS_RECOVERY, STATUS_FAILED], dtype=object)
        status = names[code]
        active = np.zeros((n, k + 4), dtype=bool)
        if todo.size:
            for i in np.flatnonzero(code[todo] == 3):
                status[todo[i]] = f"{STATUS_FAILED}: {self.solver} {statuses[i]}"
            violated = h[todo] < 0
            slack = barriers.residuals(a_hat, b_hat, w[todo])
            tight = (np.abs(slack) <= _ACTIVE_TOL) & (np.abs(a_hat).sum(axis=-1) > 0)
            changed = np.any(w[todo] != w_nom[todo], axis=1)[:, None]
            active[todo] = (tight & changed) | violated
        return w, status.astype(str), h, active

    def _recovery(self, a_hat: FloatArray, b_hat: FloatArray, violated: NDArray[np.bool_]):
        """Target velocity and rows of the recovery QP (see :meth:`solve`)."""
        g = np.sum(np.where(violated[..., None], a_hat, 0.0), axis=1)
        g_norm = np.hypot(g[:, 0], g[:, 1])
        # Violated normals that cancel (inside two opposite barriers at once): fall back to the
        # most violated one, measured as the restoring speed its row demands.
        worst = np.argmax(np.where(violated, b_hat, -np.inf), axis=1)
        fallback = a_hat[np.arange(len(worst)), worst]
        use = g_norm > 1e-9
        direction = np.where(use[:, None], g / np.where(use, g_norm, 1.0)[:, None], fallback)
        a_hat = np.where(violated[..., None], 0.0, a_hat)
        b_hat = np.where(violated, -1.0, b_hat)
        return self.speed_m_s * direction, a_hat, b_hat


class _ExactBackend:
    name = "exact"

    @staticmethod
    def solve(a_hat: FloatArray, b_hat: FloatArray, target: FloatArray):
        w, _ = exact.solve_qp(a_hat, b_hat, target)
        n = len(w)
        return w, np.ones(n, dtype=bool), ["solved"] * n


def _make_backend(solver: str):
    if solver == "exact":
        return _ExactBackend()
    if solver == "osqp":
        from marsnav.safety.osqp_backend import OSQPBackend

        return OSQPBackend()
    from marsnav.safety.cvxpy_backend import CVXPYBackend

    return CVXPYBackend()


def _bounded_nominal(w_nom: FloatArray, speed_m_s: float) -> FloatArray:
    """``w_nom`` ``(N, 2)`` with every row faster than :data:`MAX_NOMINAL_SPEED_FACTOR` · ``v``
    replaced by its direction at ``v`` (computed without overflow: scaled by its largest
    component first); the other rows are returned untouched (the same array when none is)."""
    scale = np.max(np.abs(w_nom), axis=-1)
    # |w|² > (K v)² without squaring a 1e308: compare |w/s|² against (K v / s)².
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        unit = w_nom / np.where(scale > 0, scale, 1.0)[:, None]
        norm_unit = np.hypot(unit[:, 0], unit[:, 1])
        fast = scale * norm_unit > MAX_NOMINAL_SPEED_FACTOR * speed_m_s
    if not np.any(fast):
        return w_nom
    out = w_nom.copy()
    out[fast] = speed_m_s * unit[fast] / norm_unit[fast, None]
    return out


def _validate(position: ArrayLike, boulders: ArrayLike, w_nom: ArrayLike
              ) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """Arrays as ``(N, 2)``, ``(N, k, 2)``, ``(N, 2)`` and whether the input was one problem."""
    arrays = []
    for name, value in (("position", position), ("boulders", boulders), ("w_nom", w_nom)):
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"CBFFilter: {name} must be numeric, got {value!r}") from None
        if not np.all(np.isfinite(array)):
            raise ValueError(f"CBFFilter: {name} must be finite (no NaN or inf), got {array.tolist()}")
        arrays.append(array)
    position_a, boulders_a, w_nom_a = arrays
    single = position_a.ndim == 1
    if boulders_a.size == 0 and boulders_a.shape[-1:] != (2,):
        boulders_a = boulders_a.reshape(position_a.shape[:-1] + (0, 2))
    if single:
        ok = position_a.shape == (2,) and w_nom_a.shape == (2,) and boulders_a.ndim == 2 and boulders_a.shape[1] == 2
    else:
        n = position_a.shape[0]
        ok = (position_a.shape == (n, 2) and w_nom_a.shape == (n, 2) and boulders_a.ndim == 3
              and boulders_a.shape[0] == n and boulders_a.shape[2] == 2)
    if not ok:
        raise ValueError(
            "CBFFilter expects one problem, position (2,), boulders (k, 2), w_nom (2,), or a batch, "
            f"(N, 2), (N, k, 2), (N, 2); got {position_a.shape}, {boulders_a.shape}, {w_nom_a.shape}"
        )
    if single:
        return position_a[None], boulders_a[None], w_nom_a[None], True
    return position_a, boulders_a, w_nom_a, False
