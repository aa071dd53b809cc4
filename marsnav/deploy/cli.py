"""``marsnav deploy [--world PATH] [--policy PATH] --out DIR``: one episode through the ROS 2 graph.

Exit status 0 when the rover reached the target; 1, with one line on stderr, when the episode
ended otherwise (a fault, an interruption, a timeout; the summary and plots are still written);
2 for a world or configuration the deployment refuses.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from marsnav.deploy.graph import DeployInterrupted
from marsnav.deploy.orchestrator import (
    DEFAULT_POLICY,
    DEFAULT_WORLD,
    INTERRUPTS,
    deployment_config,
    run_deployment,
)
from marsnav.deploy.parity import FREE_RUNNING_FILE, PARITY_FILE, f3_vs_f2, free_running_vs_lockstep
from marsnav.deploy.simcore import BACKENDS
from marsnav.sdf.schema import SdfError
from marsnav.system.config import FILTER_MODES

DEFAULT_PARITY_LATENCY_MS = 300.0
"""With ``--parity --free-running``: the largest latency the scenarios spread over."""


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
    parser.add_argument("--free-running", action="store_true",
                        help="the sim's clock runs at --rtf against the wall clock and publishes /clock "
                             "every physics step, as Gazebo does (default: lockstep, deterministic)")
    parser.add_argument("--rtf", type=float, default=1.0, metavar="X",
                        help="with --free-running: real-time factor, sim seconds per wall second "
                             "(default: %(default)s)")
    parser.add_argument("--command-latency-ms", type=float, default=None, metavar="MS",
                        help="every velocity command takes effect MS of sim time after it was sent "
                             f"(default 0; with --parity --free-running the scenarios spread over "
                             f"0..MS, default {DEFAULT_PARITY_LATENCY_MS:g})")
    parser.add_argument("--timeout", type=float, default=900.0, help="episode timeout in wall seconds")
    parser.add_argument("--parity", type=int, default=0, metavar="N",
                        help=f"instead of one episode: N seeded scenarios at F3 (ROS graph, lockstep) and "
                             f"F2 (in-process physics), compared (OUT/{PARITY_FILE}); with --free-running, "
                             f"F3 free-running against F3 lockstep (OUT/{FREE_RUNNING_FILE})")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed for --parity")


def fail(message: str, code: int = 1) -> int:
    print(f"marsnav deploy: {' '.join(message.split())}", file=sys.stderr)
    return code


def run(args: argparse.Namespace) -> int:
    if args.free_running and not args.rtf > 0:
        return fail(f"--rtf must be > 0, got {args.rtf}", 2)
    if args.command_latency_ms is not None and not args.command_latency_ms >= 0:
        return fail(f"--command-latency-ms must be >= 0, got {args.command_latency_ms}", 2)
    INTERRUPTS.install()
    try:
        config = deployment_config(args.policy, args.config, args.filter_mode)
        if args.parity:
            return _parity(args, config)
        summary = run_deployment(args.world, args.policy, args.out, config=config, video=not args.no_video,
                                 backend=args.backend, workspace=args.workspace, timeout_s=args.timeout,
                                 free_running=args.free_running, real_time_factor=args.rtf,
                                 command_latency_ms=args.command_latency_ms or 0.0)
    except SdfError as error:
        return fail(f"refused world: {error}", 2)
    except DeployInterrupted as error:
        return fail(f"{error} before the episode started; nothing was driven")
    except (RuntimeError, TimeoutError, OSError) as error:
        return fail(f"error: {error}")
    keys = ("event", "cycles", "sim_time_s", "episode_wall_time_s", "speedup_vs_real_time",
            "min_clearance_m", "contacts")
    print(json.dumps({k: summary[k] for k in keys}))
    for note in summary["notes"]:
        print(f"marsnav deploy: {note}", file=sys.stderr)
    print(f"wrote {args.out}/summary.json")
    return _verdict(summary, args.out)


def _verdict(summary: dict[str, Any], out: Path) -> int:
    """0 for a reached target without a fault; else one line saying what happened."""
    kept = f"summary and plots in {out}" if "trajectory" in summary["files"] else f"summary in {out}"
    contacts = len(summary["contacts"])
    stop = next((s for s in summary["stops"] if s["reason"] != "controller"), None)
    stopped = (f"; the rover was stopped at t={stop['time_s']:.1f} s ({stop['reason'].replace('_', ' ')})"
               if stop else "")
    outcome = (f"episode {summary['event']} after {summary['cycles']} cycles, {contacts} contacts, "
               f"min clearance {summary['min_clearance_m']:.2f} m")
    if summary["interrupted"]:
        return fail(f"{summary['interrupted'].lower()}: interrupted at t={summary['sim_time_s']:.1f} s sim time; "
                    f"partial episode kept ({outcome}); {kept}")
    if summary["faults"]:
        return fail(f"fault: {'; '.join(summary['faults'])}{stopped}; {outcome}; {kept}")
    if summary["event"] != "reached_target" or contacts:
        return fail(f"{outcome}{stopped}; {kept}")
    return 0


def _parity(args: argparse.Namespace, config) -> int:  # noqa: ANN001 - a SystemConfig
    if args.free_running:
        latency = args.command_latency_ms if args.command_latency_ms is not None else DEFAULT_PARITY_LATENCY_MS
        summary = free_running_vs_lockstep(args.out, config, n=args.parity, seed=args.seed, policy=args.policy,
                                           workspace=args.workspace, real_time_factor=args.rtf,
                                           max_latency_ms=latency)
        good = summary["same_events"] and summary["free_running_contacts"] == 0
    else:
        summary = f3_vs_f2(args.out, config, n=args.parity, seed=args.seed, policy=args.policy,
                           workspace=args.workspace, backend=args.backend)
        good = summary["same_events"] and summary["f3_contacts"] == 0
    print(json.dumps({k: v for k, v in summary.items() if k not in ("rows", "config")}))
    if summary.get("interrupted"):
        return fail(f"{summary['interrupted'].lower()}: interrupted after {len(summary['rows'])} of "
                    f"{args.parity} scenarios; the partial comparison is in {args.out}")
    return 0 if good else fail(f"parity failed: event mismatches in scenarios {summary['event_mismatches']}, "
                               f"see {args.out}")
