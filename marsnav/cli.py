"""The ``marsnav`` command.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their subcommand runs, so ``marsnav --help``
is instant and a subcommand's heavy dependencies (torch, MuJoCo, rclpy, Ray) load only when used.
Every subcommand takes ``--config FILE``: the system configuration (YAML or JSON) it runs with.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from marsnav.env.config import ConfigError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("marsnav.policy.train_cli", "train a PPO policy (safety filter in the loop by default)"),
    "export": ("marsnav.policy.export_cli", "export an SB3 .zip to the torch-free .npz deployment form"),
    "evaluate": ("marsnav.policy.evaluate_cli", "evaluate a policy on seeded scenarios (JSON summary)"),
    "verify": ("marsnav.verification.cli", "Monte Carlo verification campaign with confidence bounds"),
    "world": ("marsnav.sdf.cli", "write the Gazebo SDF world for a scenario"),
    "sim": ("marsnav.sim.cli", "run one closed-loop episode in physics (F2)"),
    "deploy": ("marsnav.deploy.cli", "run one episode through the real ROS 2 graph"),
    "plot": ("marsnav.deploy.plot_cli", "redraw the deployment plots from a rover log"),
    "analyze": ("marsnav.controllers.analysis_cli", "heading-loop analysis (python-control) and the F0-vs-F1 turning cost"),
    "bench": ("marsnav.benchmarks.cli", "benchmarks, one JSON line each"),
    "report": ("marsnav.report.cli", "write docs/REPORT.md from results/ and models/"),
    "config": ("marsnav.system.cli", "show the effective system configuration (and what it implies)"),
    "demo": ("marsnav.demo", "the main job on the embedded defaults (what `make demo` runs)"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="marsnav",
        description="Safe rover navigation on a 25 x 25 m Mars map: PPO policy, CBF-QP safety "
        "filter, heading controller, Monte Carlo verification, physics and ROS 2 nodes.",
    )
    from marsnav import __version__

    parser.add_argument("--version", action="version", version=f"marsnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] not in COMMANDS:
        parser.parse_args(argv or ["--help"])
        return 2
    name, rest = argv[0], argv[1:]
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    command = argparse.ArgumentParser(prog=f"marsnav {name}", description=help_text)
    command.add_argument("--config", type=Path, default=None, metavar="FILE",
                         help="system configuration (YAML or JSON: sections env, rover, filter); "
                              "default: the policy's own where there is one, else the defaults "
                              "(`marsnav config show` prints them)")
    module.add_arguments(command)
    args = command.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except ConfigError as error:
        print(f"marsnav {name}: configuration error: {error}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as error:
        print(f"marsnav {name}: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
