"""Check a slim install of marsnav (``pip install .``, no extras) in the Python that runs this.

    python scripts/check_slim_install.py [--policy models/ppo_cbf.npz] [--world sdf/mars_world.sdf]

What the deployed ROS nodes need must work with numpy and PyYAML alone, and nothing heavier may
be installed: the installed distributions are exactly marsnav, numpy and PyYAML (besides pip and
setuptools); torch, Stable-Baselines3, Gymnasium, MuJoCo, Ray, SciPy, Matplotlib, CVXPY, OSQP and
z3 cannot be imported; every marsnav module the nodes in ``ros_nodes/marsnav_ros/`` import can;
and one control cycle runs: the policy loaded from its ``.npz`` (``load_deployed_policy``), the
world read and checked (``marsnav.sdf``, ``check_world``), the obstacle reading, ``MotionCore``
(policy -> exact CBF filter -> heading controller) and one line of the TXT log written and read
back. With the DART library (``$MARSNAV_DART_LIBRARY``), the sim node's ``dart`` backend also
drives the rover for one second of the world, without MuJoCo. Prints one JSON line with what it
found (``marsnav``: where it was imported from; ``dart``: null without the library); exit status
1 and one line naming the first problem otherwise. Run it with the Python of the install.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.metadata
import importlib.util
import json
import math
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SLIM = {"marsnav", "numpy", "pyyaml"}
"""The distributions a slim install holds (normalised names)."""

INSTALLER = {"pip", "setuptools", "wheel"}
"""What ``python -m venv`` brings (not the project's)."""

HEAVY = ("torch", "stable_baselines3", "gymnasium", "mujoco", "ray", "scipy", "matplotlib", "cvxpy",
         "osqp", "z3")
"""Importable only with an extra (train, verify, sim, plots)."""


class SlimError(Exception):
    """What is wrong with the install (one line)."""


def installed_distributions() -> set[str]:
    names = {dist.metadata["Name"].lower().replace("_", "-") for dist in importlib.metadata.distributions()}
    return names - INSTALLER


def node_imports(package: Path = REPO / "ros_nodes" / "marsnav_ros") -> list[str]:
    """The ``marsnav`` modules the ROS nodes import when they start (module-level imports; an
    import inside a function is an optional feature's, such as the sim node's video)."""
    modules = set()
    for source in sorted(package.glob("*.py")):
        for node in ast.parse(source.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "marsnav":
                modules.add(node.module)
            elif isinstance(node, ast.Import):
                modules.update(a.name for a in node.names if a.name.split(".")[0] == "marsnav")
    return sorted(modules)


def one_cycle(policy_path: Path, world_path: Path) -> dict[str, object]:
    """One control cycle of the deployed path from the spawn pose; its command."""
    import numpy as np

    from marsnav.deploy.motion import MotionCore
    from marsnav.deploy.obstacles import ObstacleDetector
    from marsnav.deploy.policy import load_deployed_policy
    from marsnav.sdf import read_world
    from marsnav.sdf.check import check_world
    from marsnav.system.config import SystemConfig
    from marsnav.telemetry.log import RoverLogWriter, StepRecord, read_log

    config = SystemConfig()
    policy = load_deployed_policy(str(policy_path))
    scenario = check_world(read_world(world_path), config)
    reading = ObstacleDetector(scenario.boulders, config.env.boulder_radius_m).detect(*scenario.rover)
    core = MotionCore(policy, scenario.target, scenario.boulders, config)
    x, y, yaw = float(scenario.rover[0]), float(scenario.rover[1]), 0.0
    result = core.step(x, y, yaw, reading.distance_m, reading.direction)
    if result.error is not None:
        raise SlimError(f"MotionCore refused the first cycle: {result.error}")
    if not (math.isfinite(result.linear_m_s) and math.isfinite(result.angular_rad_s)):
        raise SlimError(f"MotionCore commanded a non-finite twist: {result}")
    d = result.decision
    record = StepRecord.of_cycle(0.0, result.position, yaw, d.direction[0], d.velocity[0],
                                 np.asarray(reading.direction), reading.distance_m, core.target,
                                 result.linear_m_s, result.angular_rad_s, bool(d.intervened[0]))
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "rover_log.txt"
        with RoverLogWriter(log) as writer:
            writer.write(record)
        if read_log(log) != [record]:
            raise SlimError("the TXT log did not read back the record written")
    return {"linear_m_s": result.linear_m_s, "angular_rad_s": result.angular_rad_s,
            "policy": type(policy).__name__}


def one_dart_second(world_path: Path) -> dict[str, float] | None:
    """One second at top speed on the sim node's DART backend; where the rover went (None: the
    DART library is not there)."""
    from marsnav.deploy.scenario import checked_scenario
    from marsnav.deploy.simcore import SimCore, make_backend
    from marsnav.sim.dart import DartUnavailable
    from marsnav.system.config import SystemConfig

    config = SystemConfig()
    try:
        plant = make_backend("dart", str(world_path))
    except DartUnavailable:
        return None
    sim = SimCore(plant, checked_scenario(str(world_path), config), config)
    x0, y0, _ = sim.pose()
    sim.receive((config.env.speed_m_s, 0.0))
    sim.run_period()  # one control period: env.dt_s, 1 s
    x, y, _ = sim.pose()
    sim.close()
    return {"moved_m": math.hypot(x - x0, y - y0)}


def check(policy_path: Path, world_path: Path) -> dict[str, object]:
    found = installed_distributions()
    if found != SLIM:
        extra, missing = sorted(found - SLIM), sorted(SLIM - found)
        raise SlimError(f"the slim install should hold exactly {sorted(SLIM)}: extra {extra}, missing {missing}")
    for name in HEAVY:
        if importlib.util.find_spec(name) is not None:
            raise SlimError(f"{name} is importable in a slim install")
    import marsnav

    modules = node_imports()
    for module in modules:
        importlib.import_module(module)
    cycle = one_cycle(policy_path, world_path)
    dart = one_dart_second(world_path)
    loaded = sorted(name for name in HEAVY if name in sys.modules)
    if loaded:
        raise SlimError(f"the node path imported {loaded}")
    return {"distributions": sorted(found), "marsnav": marsnav.__file__, "node_imports": modules,
            "cycle": cycle, "dart": dart}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=REPO / "models" / "ppo_cbf.npz")
    parser.add_argument("--world", type=Path, default=REPO / "sdf" / "mars_world.sdf")
    args = parser.parse_args(argv)
    try:
        print(json.dumps(check(args.policy, args.world)))
    except (SlimError, ImportError, OSError, ValueError) as error:
        print(f"check_slim_install: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
