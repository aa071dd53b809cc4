"""``marsnav deploy [--world PATH] [--policy PATH] --out DIR``: one episode through the ROS 2 graph."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.deploy.orchestrator import (
    DEFAULT_POLICY,
    DEFAULT_WORLD,
    deployment_config,
    run_deployment,
)
from marsnav.deploy.parity import f3_vs_f2
from marsnav.deploy.simcore import BACKENDS
from marsnav.system.config import FILTER_MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:

    parser.add_argument("--world", type=Path, default=DEFAULT_WORLD, help="SDF world (default: %(default)s)")
    parser.add_argument("--policy", default=str(DEFAULT_POLICY),
                        help="exported policy .npz or 'straight_line' (default: %(default)s)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--backend", choices=BACKENDS, default="physics",
                        help="sim node backend: MuJoCo physics from the SDF (F2), Gazebo's DART "
                             "physics (F2), or F1 kinematics")
    parser.add_argument("--filter", dest="filter_mode", choices=FILTER_MODES, default=None,
                        help="override the configuration's filter mode (default: the policy's own "
                             "configuration, or --config)")
    parser.add_argument("--workspace", type=Path, default=None,
                        help="colcon workspace to build into or reuse (default: OUT/ros_ws)")
    parser.add_argument("--no-video", action="store_true", help="skip rover.mp4 (faster)")
    parser.add_argument("--timeout", type=float, default=900.0, help="episode timeout in wall seconds")
    parser.add_argument("--parity", type=int, default=0, metavar="N",
                        help="instead of one episode: N seeded scenarios at F3 (ROS graph) and F2 "
                        "(in-process physics), compared; writes OUT/parity.json")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed for --parity")


def run(args: argparse.Namespace) -> int:
    config = deployment_config(args.policy, args.config, args.filter_mode)
    if args.parity:
        summary = f3_vs_f2(args.out, config, n=args.parity, seed=args.seed, policy=args.policy,
                           workspace=args.workspace)
        print(json.dumps({k: v for k, v in summary.items() if k != "rows"}))
        return 0 if summary["same_events"] and summary["f3_contacts"] == 0 else 1
    summary = run_deployment(args.world, args.policy, args.out, config=config, video=not args.no_video,
                             backend=args.backend, workspace=args.workspace, timeout_s=args.timeout)
    keys = ("event", "cycles", "sim_time_s", "episode_wall_time_s", "speedup_vs_real_time",
            "min_clearance_m", "contacts")
    print(json.dumps({k: summary[k] for k in keys}))
    print(f"wrote {args.out}/summary.json")
    return 0 if summary["event"] == "reached_target" else 1
