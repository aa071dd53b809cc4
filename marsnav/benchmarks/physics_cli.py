"""``marsnav bench sim``: the F2 physics benchmark (:mod:`marsnav.benchmarks.physics`), MuJoCo
and DART side by side, as one JSON line."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.benchmarks.physics import agreement, dart_figures, mujoco_figures
from marsnav.cli import UsageError
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.sim.dart import DartUnavailable, library
from marsnav.sim.plant import PHYSICS_ENGINES
from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=3, help="speed runs per engine (median)")
    parser.add_argument("--world", type=Path, default=None, help="SDF world (default: the shipped world)")
    parser.add_argument("--engines", nargs="+", choices=PHYSICS_ENGINES, default=list(PHYSICS_ENGINES))


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    world = Path(args.world) if args.world is not None else SHIPPED_WORLD
    if not world.is_file():
        raise UsageError(f"world file {world} does not exist")
    if "dart" in args.engines:
        try:
            library()
        except DartUnavailable as error:
            raise UsageError(f"{error} (or pass --engines mujoco)") from None
    result: dict[str, Any] = {"benchmark": "sim", "world": str(world), "repeats": args.repeats}
    figures = {"mujoco": mujoco_figures, "dart": dart_figures}
    for engine in args.engines:
        result[engine] = figures[engine](world, config, args.repeats)
    if "mujoco" in result and "dart" in result:
        result["agreement"] = agreement(result["mujoco"], result["dart"])
    print(json.dumps(result))
    finite = all(np.isfinite(result[e]["x_real_time"]) for e in args.engines)
    return 0 if finite else 1
