"""OSQP as the general QP back end: set up once, then ``update`` + warm start per solve.

The filter's QP has 2 variables and a fixed number ``m`` of rows for a given boulder count, so
one OSQP workspace per ``m`` is set up with a dense sparsity pattern (a boulder row's normal can
have a zero entry; OSQP requires the pattern to stay fixed between ``update`` calls). Every
solve's status is checked; a problem that is not ``solved`` is reported, never used silently.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from marsnav.safety.one_by_one import solve_each

FloatArray = NDArray[np.float64]

# Tight tolerances plus solution polishing: the filter's answer is compared with the exact
# solver's at 1e-6, and polishing recovers the active set's exact solution.
_SETTINGS = dict(verbose=False, eps_abs=1e-9, eps_rel=1e-9, eps_prim_inf=1e-9, eps_dual_inf=1e-9,
                 polishing=True, polish_refine_iter=5, max_iter=20000, warm_starting=True)


class OSQPBackend:
    """Solves ``min ‖w − t‖² s.t. âⱼᵀw ≥ b̂ⱼ`` problem by problem with reused workspaces."""

    name = "osqp"

    def __init__(self) -> None:
        self._workspaces: dict[int, osqp.OSQP] = {}
        self._last: dict[int, tuple[FloatArray, FloatArray]] = {}

    def _workspace(self, m: int) -> osqp.OSQP:
        solver = self._workspaces.get(m)
        if solver is None:
            p = sp.csc_matrix(np.eye(2))
            pattern = sp.csc_matrix((np.ones(2 * m), np.tile(np.arange(m), 2), np.array([0, m, 2 * m])),
                                    shape=(m, 2))
            solver = osqp.OSQP()
            solver.setup(p, np.zeros(2), pattern, -np.ones(m), np.full(m, np.inf), **_SETTINGS)
            self._workspaces[m] = solver
            self._last[m] = (np.zeros(2), np.zeros(m))
        return solver

    def solve(self, a_hat: FloatArray, b_hat: FloatArray, target: FloatArray
              ) -> tuple[FloatArray, NDArray[np.bool_], list[str]]:
        """Args as :func:`marsnav.safety.exact.solve_qp`. Returns ``(w, ok, statuses)``."""
        m = b_hat.shape[1]
        solver = self._workspace(m)

        def solve_one(a_r: FloatArray, b_r: FloatArray, target_r: FloatArray) -> tuple[FloatArray | None, str]:
            if np.all(a_r @ target_r >= b_r):
                # The target is feasible (a recovery velocity no other row objects to): it is
                # the minimiser, and OSQP would only polish an empty active set.
                return target_r, "solved"
            # Column-major data of the dense (m, 2) pattern.
            solver.update(q=-target_r, l=b_r, Ax=np.ascontiguousarray(a_r.T).ravel())
            x0, y0 = self._last[m]
            solver.warm_start(x=x0, y=y0)
            result = solver.solve(raise_error=False)
            if result.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
                # A warm start from a very different problem can stall ADMM: retry once cold,
                # and check that status too.
                solver.warm_start(x=np.zeros(2), y=np.zeros(m))
                result = solver.solve(raise_error=False)
            if result.info.status_val == osqp.SolverStatus.OSQP_SOLVED and np.all(np.isfinite(result.x)):
                self._last[m] = (result.x.copy(), result.y.copy())
                return result.x, str(result.info.status)
            self._last[m] = (np.zeros(2), np.zeros(m))
            return None, str(result.info.status)

        return solve_each(a_hat, b_hat, target, solve_one)
