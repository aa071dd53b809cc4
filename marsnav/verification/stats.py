"""Confidence bounds and summaries for Monte Carlo campaigns.

Pure functions of counts and samples: ``wilson_interval`` for the success rate,
``clopper_pearson_upper`` for the collision probability (exact, one-sided), and
``ratio_summary`` for the time relative to the oracle.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats as _stats


def _check_counts(successes: int, trials: int) -> None:
    if isinstance(successes, bool) or isinstance(trials, bool):
        raise TypeError("counts must be integers, not booleans")
    if int(successes) != successes or int(trials) != trials:
        raise ValueError(f"counts must be integers, got {successes!r} of {trials!r}")
    if trials < 1:
        raise ValueError(f"need at least one trial, got n = {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"count must lie in [0, n] = [0, {trials}], got {successes}")


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided Wilson score interval for a binomial proportion (SciPy's ``binomtest``).

    Args:
        successes: number of successes ``k`` (0 ≤ k ≤ n).
        trials: number of trials ``n`` (≥ 1).
        confidence: two-sided coverage, 0.95 by default.

    Returns:
        ``(low, high)``, both in ``[0, 1]``. Unlike the normal approximation it never leaves
        ``[0, 1]`` and stays informative at ``k = 0`` or ``k = n``.
    """
    _check_counts(successes, trials)
    _check_confidence(confidence)
    interval = _stats.binomtest(int(successes), int(trials)).proportion_ci(confidence, method="wilson")
    return float(interval.low), float(interval.high)


def clopper_pearson_upper(events: int, trials: int, confidence: float = 0.95) -> float:
    """Exact one-sided Clopper–Pearson upper bound on a binomial probability.

    The smallest ``p`` with ``P(X ≤ events | n, p) ≤ 1 − confidence``: the upper end of the exact
    two-sided interval at coverage ``2·confidence − 1`` (SciPy's ``binomtest``, method
    ``exact``). With 0 events in ``n`` trials it is ``1 − (1 − confidence)^(1/n)`` ≈ 3/n for 95%
    (the "rule of three").

    Args:
        events: observed events ``k`` (e.g. collisions), 0 ≤ k ≤ n.
        trials: episodes ``n`` (≥ 1).
        confidence: one-sided coverage, 0.95 by default.

    Returns:
        the upper bound in ``(0, 1]`` (exactly 1 when ``events == trials``).
    """
    _check_counts(events, trials)
    _check_confidence(confidence)
    if not confidence > 0.5:
        raise ValueError(f"a one-sided bound needs confidence above 0.5, got {confidence!r}")
    interval = _stats.binomtest(int(events), int(trials)).proportion_ci(2.0 * confidence - 1.0, method="exact")
    return float(interval.high)


def ratio_summary(values: ArrayLike) -> dict[str, float | int | None]:
    """Mean, median, 95th percentile, minimum and maximum of the finite entries of ``values``.

    Used for the time relative to the oracle (dimensionless, ≥ 1 up to step quantisation).
    Returns ``None`` statistics (and ``n = 0``) when no finite value exists, so a row where the
    rover never arrived still has a well-formed entry.
    """
    array = np.asarray(values, dtype=np.float64).ravel()
    array = array[np.isfinite(array)]
    if array.size == 0:
        return {"n": 0, "mean": None, "p50": None, "p95": None, "min": None, "max": None}
    return {
        "n": int(array.size),
        "mean": float(np.mean(array)),
        "p50": float(np.percentile(array, 50)),
        "p95": float(np.percentile(array, 95)),
        "min": float(np.min(array)),
        "max": float(np.max(array)),
    }
