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


def emit(name: str, figures: dict[str, Any]) -> dict[str, Any]:
    """Print the benchmark's single JSON line (with the machine it ran on) and return it."""
    line = {"benchmark": name, "marsnav": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "machine": platform.machine(), **figures}
    print(json.dumps(line, sort_keys=False))
    return line
