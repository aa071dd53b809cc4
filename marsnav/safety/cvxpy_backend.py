"""CVXPY as the readable reference: the QP written as it reads in docs/ARCHITECTURE.md ("Safety").

Slow (a conic solver behind a modelling layer) and meant for tests and benchmarks; one
parametrised problem per row count ``m`` is compiled once and re-solved with new parameters.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

from marsnav.safety.one_by_one import solve_each

FloatArray = NDArray[np.float64]


class CVXPYBackend:
    """``minimize ‖w − w_nom‖²  subject to  A w ≥ b`` with CVXPY (Clarabel)."""

    name = "cvxpy"

    def __init__(self) -> None:
        self._problems: dict[int, tuple[cp.Problem, cp.Variable, cp.Parameter, cp.Parameter, cp.Parameter]] = {}

    def _problem(self, m: int):
        if m not in self._problems:
            w = cp.Variable(2)
            a = cp.Parameter((m, 2))
            b = cp.Parameter(m)
            w_nom = cp.Parameter(2)
            problem = cp.Problem(cp.Minimize(cp.sum_squares(w - w_nom)), [a @ w >= b])
            self._problems[m] = (problem, w, a, b, w_nom)
        return self._problems[m]

    def solve(self, a_hat: FloatArray, b_hat: FloatArray, target: FloatArray
              ) -> tuple[FloatArray, NDArray[np.bool_], list[str]]:
        """Args as :func:`marsnav.safety.exact.solve_qp`. Returns ``(w, ok, statuses)``."""
        problem, w, a, b, w_nom = self._problem(b_hat.shape[1])

        def solve_one(a_r: FloatArray, b_r: FloatArray, target_r: FloatArray) -> tuple[FloatArray | None, str]:
            a.value, b.value, w_nom.value = a_r, b_r, target_r
            try:
                problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                              tol_feas=1e-12)
                status = problem.status
            except cp.error.SolverError as error:
                status = f"solver error ({error})"
            if status == cp.OPTIMAL and w.value is not None and np.all(np.isfinite(w.value)):
                return w.value, str(status)
            return None, str(status)

        return solve_each(a_hat, b_hat, target, solve_one)
