"""Benchmark of the F2 physics: simulated seconds per wall-clock second, one JSON line.

Measured in the same run: the bare MuJoCo step loop of the same model (the floor
no emulation can beat), the simulation driving straight (DiffDrive steady: steps batched), the
simulation turning in place every other second (limiters ramping: steps one at a time), and one
closed-loop F2 episode (straight line + the configuration's filter on the shipped world). Each figure is
the median of ``--repeats`` runs; ratios are against the bare loop.

    python -m marsnav.sim.bench [--seconds 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import mujoco
import numpy as np


def _median_rate(run, seconds: float, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        rates.append(seconds / (time.perf_counter() - start))
    return statistics.median(rates)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3)


def run(args: argparse.Namespace) -> int:
    from marsnav.controllers import StraightLinePolicy
    from marsnav.env.scenario import ScenarioBatch
    from marsnav.sdf.world import SHIPPED_WORLD, read_scenario
    from marsnav.sim import load_world
    from marsnav.system.fidelities import rollout
    from marsnav.system.io import load_config

    config = load_config(args.config)
    turn_rate = config.rover.max_turn_rate_rad_s

    seconds = float(args.seconds)
    sim = load_world(SHIPPED_WORLD)
    steps = round(seconds / sim.options.timestep_s)
    bare_data = mujoco.MjData(sim.model)
    bare = _median_rate(lambda: mujoco.mj_step(sim.model, bare_data, steps), seconds, args.repeats)

    def straight() -> None:
        s = load_world(SHIPPED_WORLD)
        s.apply(config.env.speed_m_s, 0.0)
        s.advance(seconds)

    def turning() -> None:
        s = load_world(SHIPPED_WORLD)
        for k in range(int(seconds)):
            s.apply(0.0, turn_rate if k % 2 == 0 else 0.0)
            s.advance(1.0)

    drive = _median_rate(straight, seconds, args.repeats)
    turn = _median_rate(turning, seconds, args.repeats)
    start = time.perf_counter()
    batch = rollout("F2", StraightLinePolicy(), ScenarioBatch.stack([read_scenario(SHIPPED_WORLD)]), config)
    wall = time.perf_counter() - start
    result = {
        "benchmark": "sim", "timestep_s": sim.options.timestep_s,
        "bare_mujoco_x_real_time": bare, "drive_x_real_time": drive, "turn_x_real_time": turn,
        "drive_vs_bare": drive / bare, "turn_vs_bare": turn / bare,
        "episode": {"event": int(batch.event[0]), "cycles": int(batch.steps[0]),
                    "contacts": int(batch.extra["contacts"][0]), "wall_s": wall,
                    "x_real_time": float(batch.time_s[0]) / wall},
        "bare_us_per_step": 1e6 * sim.options.timestep_s / bare,
    }
    print(json.dumps(result))
    return 0 if np.isfinite(drive) else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m marsnav.sim.bench", description=__doc__)
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
