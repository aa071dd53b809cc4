"""Timing helpers shared by the benchmarks: medians of repeats, one JSON line out."""

from __future__ import annotations

import json
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from marsnav import __version__


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``repeats`` calls of ``fn`` (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def paired_median_seconds(first: Callable[[], object], second: Callable[[], object], repeats: int
                          ) -> tuple[float, float]:
    """Median wall times of ``repeats`` calls of each of two functions, called in turns (after
    one warm-up call of each), so that a load that comes and goes weighs on both alike."""
    first(), second()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for fn, out in ((first, times[0]), (second, times[1])):
            start = time.perf_counter()
            fn()
            out.append(time.perf_counter() - start)
    return statistics.median(times[0]), statistics.median(times[1])


def emit(name: str, figures: dict[str, Any]) -> dict[str, Any]:
    """Print the benchmark's single JSON line (with the machine it ran on) and return it."""
    line = {"benchmark": name, "marsnav": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "machine": platform.machine(), **figures}
    print(json.dumps(line, sort_keys=False))
    return line
