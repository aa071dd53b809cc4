"""Change the rover's speed in a configuration file (docs/USAGE.md, 4).

    python examples/change_rover_speed.py [--out DIR]

``env.speed_m_s`` is one setting of the one configuration (docs/ARCHITECTURE.md, 3): it reaches the
env's step, the filter's rows, the controller's speed limit, the deployment margin, F1's cycle
limit, DiffDrive's limits in the SDF world and the ROS parameters. A policy's training
configuration may only make a run more conservative: slower than it was trained is taken as
given, faster is capped at its training speed (the summary's ``config`` says which speed ran).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from marsnav import resources
from marsnav.cli import main as marsnav


def run(out: Path, episodes: int = 100, seed: int = 99) -> dict[str, object]:
    out.mkdir(parents=True, exist_ok=True)
    slow, fast = out / "slow.yaml", out / "fast.yaml"
    slow.write_text("env:\n  speed_m_s: 0.3   # m/s (default 0.5)\n")
    fast.write_text("env:\n  speed_m_s: 0.7\n")
    result: dict[str, object] = {}
    # what the setting implies (the derived numbers: margins, cycle limit, DiffDrive limits)
    if marsnav(["config", "show", "--config", str(slow)]) != 0:
        raise SystemExit("config show failed")
    # the world file carries it (DiffDrive's velocity limits)
    world = out / "slow_world.sdf"
    if marsnav(["world", "--config", str(slow), "--seed", "3", "--out", str(world)]) != 0:
        raise SystemExit("marsnav world failed")
    result["world_max_linear_velocity"] = float(re.search(r"<max_linear_velocity>([^<]+)<", world.read_text()).group(1))
    # the shipped policy at its training speed, slower, and (capped) faster
    policy = str(resources.shipped_policy(resources.DEPLOYED_POLICY))
    for name, config in (("default", None), ("slow", slow), ("fast", fast)):
        summary = out / f"evaluate_{name}.json"
        args = ["evaluate", "--policy", policy, "--episodes", str(episodes), "--seed", str(seed), "--fidelity", "F1",
                "--out", str(summary)]
        if marsnav(args + (["--config", str(config)] if config else [])) != 0:
            raise SystemExit(f"evaluate ({name}) failed")
        data = json.loads(summary.read_text())
        result[name] = {"speed_m_s": data["config"]["env"]["speed_m_s"], "mean_time_s": data["mean_time_s"],
                        "success_rate": data["success_rate"]}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("speed"))
    args = parser.parse_args()
    print(json.dumps(run(args.out), indent=1))


if __name__ == "__main__":
    main()
