"""``marsnav bench filter``: the exact safety filter against OSQP and CVXPY on the same problems.

Problems are drawn like the campaigns see them: seeded scenarios (6 boulders, 4 walls), the rover
placed either anywhere on the map or in the band where the filter acts (0-1.5 m outside a
guarded circle), heading anywhere at full speed. Reports the median single-problem latency of
each solver (one ``.filter`` call per problem, single-problem shapes) on all problems and on the
problems the filter has to correct (the headline ratios: a feasible nominal exits before any
solver runs), the batched exact throughput at ``--batch`` problems per call (median and best of
``--repeats``), the answers' disagreement, and the machine's load (shared machines are noisy).
Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from marsnav.compose.factory import build_filter
from marsnav.compose.fidelities import rollout
from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.env import sample_scenarios
from marsnav.safety import SOLVERS, CBFFilter
from marsnav.system.config import SystemConfig
from marsnav.system.io import load_config

TARGETS = {"exact_single_us_max": 20.0, "speedup_vs_cvxpy_min": 50.0, "batched_per_s_min": 1_000_000.0}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="seed of the random problems")
    parser.add_argument("--problems", type=int, default=2000, help="single problems per solver "
                        "(CVXPY uses the first --cvxpy-problems of them)")
    parser.add_argument("--cvxpy-problems", type=int, default=200, help="problems timed with CVXPY")
    parser.add_argument("--batch", type=int, default=4096, help="batch size N of the throughput test")
    parser.add_argument("--repeats", type=int, default=50, help="timed batched calls (median)")
    parser.add_argument("--near-share", type=float, default=0.5,
                        help="share of problems placed where the filter acts (0..1)")
    parser.add_argument("--deadlock-episodes", type=int, default=0,
                        help="also run this many straight-line + filter episodes (F0, seeded "
                        "scenarios) and report how many stall until the timeout (0: skip)")


def problems(seed: int, n: int, near_share: float, flt: CBFFilter):
    """``n`` random problems ``(position (n, 2), boulders (n, 6, 2), w_nom (n, 2))`` in the safe set."""
    rng = np.random.default_rng(seed)
    batch = sample_scenarios(rng, n)
    angle = rng.uniform(-np.pi, np.pi, n)
    ring = batch.boulders[:, 0] + (flt.guarded_radius_m + rng.uniform(0.0, 1.5, n))[:, None] * np.stack(
        [np.cos(angle), np.sin(angle)], axis=1)
    position = np.where((rng.uniform(size=n) < near_share)[:, None], ring, rng.uniform(0, flt.map_size_m, (n, 2)))
    # keep to the safe set: a ring point pushed off the map or into another disk is redrawn
    for _ in range(100):
        bad = np.any(flt.barriers(position, batch.boulders) < 0, axis=1)
        if not bad.any():
            break
        position[bad] = rng.uniform(0, flt.map_size_m, (int(bad.sum()), 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    w_nom = flt.speed_m_s * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return position, batch.boulders, w_nom


def _single_latencies(flt: CBFFilter, position, boulders, w_nom, n: int) -> np.ndarray:
    times = np.empty(n)
    call = flt.filter
    for i in range(n):
        p, b, w = position[i], boulders[i], w_nom[i]
        start = time.perf_counter()
        call(p, b, w)
        times[i] = time.perf_counter() - start
    return times


def _median_us(flt: CBFFilter, position, boulders, w_nom, rows: np.ndarray) -> float:
    return float(np.median(_single_latencies(flt, position[rows], boulders[rows], w_nom[rows], rows.size))) * 1e6


def deadlocks(seed: int, episodes: int, config: SystemConfig) -> dict:
    """Straight line to the target through the configuration's filter at F0: how often it stalls
    (the CBF deadlock)."""
    batch = rollout("F0", StraightLinePolicy(), sample_scenarios(np.random.default_rng(seed), episodes,
                                                                 config.env), config)
    counts = batch.counts()
    return {"episodes": episodes, "seed": seed, "counts": counts,
            "deadlock_rate": counts["timeout"] / episodes,
            "intervened_share": float(np.mean(batch.interventions > 0)),
            "max_steps": int(batch.steps.max())}


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    base = config.replace(**{"filter.mode": "assignment"})
    filters = {s: build_filter(base.replace(**{"filter.solver": s})) for s in SOLVERS}
    exact = filters["exact"]
    n = max(args.problems, args.batch)
    position, boulders, w_nom = problems(args.seed, n, args.near_share, exact)
    status = exact.solve(position, boulders, w_nom).status
    # Two sets of single problems: all of them (most pass the nominal through, a fast exit
    # common to every solver), and those the QP really has to solve, where solvers differ.
    sets = {"all": np.arange(args.problems), "corrected": np.flatnonzero(status != "nominal")[:args.problems]}
    limit = {"exact": args.problems, "osqp": args.problems, "cvxpy": args.cvxpy_problems}
    for flt in filters.values():  # warm up: imports, workspaces, the compiled CVXPY problem
        _single_latencies(flt, position, boulders, w_nom, 5)
    latency_us = {name: {s: round(_median_us(flt, position, boulders, w_nom, rows[:limit[s]]), 2)
                         for s, flt in filters.items()} for name, rows in sets.items()}
    # correctness beside speed: the same answers on the timed corrected problems
    rows = sets["corrected"][:args.cvxpy_problems]
    exact_w = exact.filter(position[rows], boulders[rows], w_nom[rows])
    disagreement = {s: float(np.max(np.abs(filters[s].filter(position[rows], boulders[rows], w_nom[rows]) - exact_w)))
                    for s in ("osqp", "cvxpy")}

    bp, bb, bw = position[:args.batch], boulders[:args.batch], w_nom[:args.batch]
    exact.filter(bp, bb, bw)
    batch_times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        exact.filter(bp, bb, bw)
        batch_times.append(time.perf_counter() - start)
    batch_s = float(np.median(batch_times))
    # the worst case for the batch: every problem needs the QP (corrected problems, tiled)
    hard = np.resize(np.flatnonzero(status != "nominal"), args.batch)
    hp, hb, hw = position[hard], boulders[hard], w_nom[hard]
    hard_times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        exact.filter(hp, hb, hw)
        hard_times.append(time.perf_counter() - start)
    corrected_share = float(np.mean(status[:args.batch] != "nominal"))
    hot = latency_us["corrected"]
    per_s = args.batch / batch_s
    report = {
        "benchmark": "filter",
        "seed": args.seed, "boulders": int(boulders.shape[1]), "walls": 4,
        "near_share": args.near_share, "batch_corrected_share": round(corrected_share, 4),
        "single_problems": {name: {s: int(min(len(r), limit[s])) for s in filters} for name, r in sets.items()},
        "median_latency_us": latency_us,
        "speedup_exact_vs_cvxpy": round(hot["cvxpy"] / hot["exact"], 1),
        "speedup_exact_vs_osqp": round(hot["osqp"] / hot["exact"], 1),
        "speedup_exact_vs_cvxpy_all": round(latency_us["all"]["cvxpy"] / latency_us["all"]["exact"], 1),
        "speedup_exact_vs_osqp_all": round(latency_us["all"]["osqp"] / latency_us["all"]["exact"], 1),
        "batch": args.batch, "batch_median_ms": round(batch_s * 1e3, 3),
        "batch_best_ms": round(min(batch_times) * 1e3, 3),
        "batched_problems_per_s": round(per_s),
        "batched_problems_per_s_best": round(args.batch / min(batch_times)),
        "batched_all_corrected_problems_per_s": round(args.batch / float(np.median(hard_times))),
        "batched_vs_single_exact": round(per_s / (1e6 / latency_us["all"]["exact"]), 1),
        "max_abs_disagreement_vs_exact": disagreement,
        "targets": TARGETS,
        "meets_targets": bool(hot["exact"] <= TARGETS["exact_single_us_max"]
                              and latency_us["all"]["exact"] <= TARGETS["exact_single_us_max"]
                              and hot["cvxpy"] / hot["exact"] >= TARGETS["speedup_vs_cvxpy_min"]
                              and per_s >= TARGETS["batched_per_s_min"]),
        "python": platform.python_version(), "numpy": np.__version__,
        "load_average_1min": round(os.getloadavg()[0], 2), "cpu_count": os.cpu_count(),
    }
    if args.deadlock_episodes > 0:
        report["straight_line_deadlock"] = {
            f"{mode}_filter": deadlocks(args.seed, args.deadlock_episodes, config.replace(**{"filter.mode": mode}))
            for mode in ("assignment", "deployment")}
    print(json.dumps(report))
    return 0
