"""The loop the general QP back ends (OSQP, CVXPY) share: a batch solved problem by problem.

The exact solver is batched in numpy; the reference solvers answer one problem per call, and
both report a batch the same way: the minimisers, which problems were solved, and each
problem's solver status (what :class:`~marsnav.safety.CBFFilter` names in a failure).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

SolveOne = Callable[[FloatArray, FloatArray, FloatArray], tuple[FloatArray | None, str]]
"""``(a (m, 2), b (m,), target (2,)) -> (w (2,) or None when not solved, status)``."""


def solve_each(a_hat: FloatArray, b_hat: FloatArray, target: FloatArray, solve_one: SolveOne
               ) -> tuple[FloatArray, NDArray[np.bool_], list[str]]:
    """``solve_one`` on each problem of the batch (args as :func:`marsnav.safety.exact.solve_qp`:
    ``(n, m, 2)``, ``(n, m)``, ``(n, 2)``). Returns ``(w (n, 2), ok (n,), statuses)``; ``w`` is
    0 where a problem was not solved."""
    n = len(b_hat)
    w = np.zeros((n, 2))
    ok = np.zeros(n, dtype=bool)
    statuses = []
    for r in range(n):
        solution, status = solve_one(a_hat[r], b_hat[r], target[r])
        if solution is not None:
            w[r] = solution
            ok[r] = True
        statuses.append(status)
    return w, ok, statuses
