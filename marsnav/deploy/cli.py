"""``marsnav deploy [--world PATH] [--policy PATH] --out DIR``: one episode through the ROS 2 graph.

Exit status 0 when the rover reached the target; 1, with one line on stderr, when the episode
ended otherwise (a node's fault, the sim's, the wall-clock timeout; the summary, the log and the
plots are still written); 2 for a flag, an ``--out``, a world or a configuration the deployment
refuses; 128 + the signal (130, 143) when SIGINT or SIGTERM interrupted it (the partial episode's
summary and plots are kept).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from pathlib import Path

from marsnav.cli import UsageError, output_dir
from marsnav.deploy.graph import DeployInterrupted, DomainHeld
from marsnav.deploy.orchestrator import (
    DEFAULT_POLICY,
    DEFAULT_WORLD,
    INTERRUPTS,
    DeploymentResult,
    deployment_config,
    run_deployment,
)
from marsnav.deploy.params import BACKENDS, max_command_latency_ms
from marsnav.deploy.parity import FREE_RUNNING_FILE, PARITY_FILE, f3_vs_f2, free_running_vs_lockstep
from marsnav.deploy.simcore import friction_problem
from marsnav.policy.loading import require_trusted_file
from marsnav.policy.signing import (
    add_trust_arguments,
    node_environment,
    trusted_keys_of,
)
from marsnav.sdf.schema import SdfError
from marsnav.sim.film import FilmSettings, add_film_arguments
from marsnav.system.config import FILTER_MODES
from marsnav.system.safety_settings import unfiltered_warning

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
                        help="override the configuration's filter mode (default: --config's or the "
                             "defaults', made no weaker by the policy's; none: no filter, said on stderr "
                             "and in the summary)")
    parser.add_argument("--workspace", type=Path, default=None,
                        help="colcon workspace to build into or reuse (default: OUT/ros_ws)")
    parser.add_argument("--no-video", action="store_true", help="skip the film rover.mp4 (faster)")
    add_film_arguments(parser)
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
    add_trust_arguments(parser)


def fail(message: str, code: int = 1) -> int:
    print(f"marsnav deploy: {' '.join(message.split())}", file=sys.stderr)
    return code


def interrupted_exit(name: str) -> int:
    """128 + the number of the signal ``name`` (``SIGINT`` 130, ``SIGTERM`` 143), as
    :mod:`marsnav.cli` promises for an interrupted command."""
    return 128 + int(signal.Signals[name])


def _check_flags(args: argparse.Namespace) -> str | None:
    """What is wrong with the flags that need no configuration, naming the flag (or None)."""
    if args.free_running and not (args.rtf > 0 and math.isfinite(args.rtf)):
        return f"--rtf must be > 0, got {args.rtf}"
    latency = args.command_latency_ms
    if latency is not None and not math.isfinite(latency):
        return f"--command-latency-ms must be a finite number of milliseconds, got {latency}"
    if latency is not None and not latency >= 0:
        return f"--command-latency-ms must be >= 0, got {latency}"
    return None


def _check_latency(args: argparse.Namespace, config) -> str | None:  # noqa: ANN001 - a SystemConfig
    """``--command-latency-ms`` must stay below one control period of ``config``."""
    bound = max_command_latency_ms(config)
    if args.command_latency_ms is not None and args.command_latency_ms >= bound:
        return (f"--command-latency-ms must be below one control period ({bound:g} ms: env.dt_s = "
                f"{config.env.dt_s:g} s), got {args.command_latency_ms:g}")
    return None


def _check_disturbance(args: argparse.Namespace, config) -> str | None:  # noqa: ANN001 - a SystemConfig
    """What the sim node cannot run of ``config.disturbance`` with these flags (naming the
    flag and the key), or None. (A world file without the wheel friction asked for is refused as
    a world.)"""
    latency_s = config.disturbance.command_latency_s
    spread = args.parity and args.free_running and args.command_latency_ms is None
    latency_ms = DEFAULT_PARITY_LATENCY_MS if spread else (args.command_latency_ms or 0.0)
    if latency_s > 0 and latency_ms > 0:
        given = (f"(--parity --free-running spreads it over 0..{latency_ms:g} ms by default)" if spread
                 else f"({latency_ms:g} ms)")
        return (f"--command-latency-ms {given} and disturbance.command_latency_s ({latency_s:g} s) are both set: "
                "they are the one command latency at the sim; set only one")
    if not args.parity:
        return friction_problem(args.backend, None, config) if args.backend == "kinematic" else None
    return None


def _check_out(out: Path) -> None:
    """``--out`` as a writable folder, or :class:`UsageError` naming it (exit 2)."""
    try:
        output_dir(out)
    except OSError as error:  # e.g. a component longer than the file system allows
        raise UsageError(f"--out {out} cannot be used ({error.strerror or error}); choose a writable "
                         "folder") from None


def run(args: argparse.Namespace) -> int:
    problem = _check_flags(args)
    if problem is not None:
        return fail(problem, 2)
    INTERRUPTS.install()
    try:
        trusted = trusted_keys_of(args)
        require_trusted_file(args.policy, trusted)  # the nodes check again (node_environment)
        config = deployment_config(args.policy, args.config, args.filter_mode)
        problem = _check_latency(args, config) or _check_disturbance(args, config)
        if problem is not None:
            return fail(problem, 2)
        _check_out(args.out)
        warning = unfiltered_warning("marsnav deploy", config)
        if warning:
            print(warning, file=sys.stderr)
        if args.parity:
            return _parity(args, config)
        film = False if args.no_video else FilmSettings(speed=args.video_speed, camera=args.camera)
        summary = run_deployment(args.world, args.policy, args.out, config=config, video=film,
                                 backend=args.backend, workspace=args.workspace, timeout_s=args.timeout,
                                 free_running=args.free_running, real_time_factor=args.rtf,
                                 command_latency_ms=args.command_latency_ms or 0.0, env=node_environment(trusted))
    except SdfError as error:
        return fail(f"refused world: {error}", 2)
    except DeployInterrupted as error:
        return fail(f"{error} before the episode started; nothing was driven", 128 + error.signum)
    except DomainHeld as error:
        return fail(str(error), 2)
    except (RuntimeError, TimeoutError, OSError) as error:
        return fail(f"error: {error}")
    keys = ("event", "cycles", "sim_time_s", "episode_wall_time_s", "speedup_vs_real_time",
            "min_clearance_m", "contacts", "filter")
    document = summary.to_dict()
    print(json.dumps({k: document[k] for k in keys}))
    for note in summary.notes:
        print(f"marsnav deploy: {note}", file=sys.stderr)
    print(f"wrote {args.out}/summary.json")
    return _verdict(summary, args.out)


def _verdict(summary: DeploymentResult, out: Path) -> int:
    """0 for a reached target without a fault; else one line saying what happened (exit 1;
    128 + the signal for an interrupted deployment)."""
    kept = f"summary and plots in {out}" if "trajectory" in summary.files else f"summary in {out}"
    stop = next((s for s in summary.stops or () if s["reason"] != "controller"), None)
    stopped = (f"; the rover was stopped at t={stop['time_s']:.1f} s ({stop['reason'].replace('_', ' ')})"
               if stop else "")
    if summary.contacts is None:  # the sim's record was lost with it
        outcome = (f"episode {summary.event} after {summary.cycles} cycles in the log (contacts and clearance "
                   "unknown: the sim kept them)")
    else:
        outcome = (f"episode {summary.event} after {summary.cycles} cycles, {len(summary.contacts)} contacts, "
                   f"min clearance {summary.min_clearance_m:.2f} m")
    if summary.interrupted:
        at = f"t={summary.sim_time_s:.1f} s sim time" if summary.sim_time_s is not None else "the start"
        return fail(f"{summary.interrupted.lower()}: interrupted at {at}; partial episode kept ({outcome}); {kept}",
                    interrupted_exit(summary.interrupted))
    if summary.faults:
        return fail(f"fault: {'; '.join(summary.faults)}{stopped}; {outcome}; {kept}")
    if summary.event != "reached_target" or summary.contacts:
        return fail(f"{outcome}{stopped}; {kept}")
    return 0


def _parity(args: argparse.Namespace, config) -> int:  # noqa: ANN001 - a SystemConfig
    if args.free_running:
        latency = args.command_latency_ms if args.command_latency_ms is not None else DEFAULT_PARITY_LATENCY_MS
        summary = free_running_vs_lockstep(args.out, config, n=args.parity, seed=args.seed, policy=args.policy,
                                           workspace=args.workspace, real_time_factor=args.rtf,
                                           max_latency_ms=latency, backend=args.backend)
        good = summary["same_events"] and summary["free_running_contacts"] == 0
    else:
        summary = f3_vs_f2(args.out, config, n=args.parity, seed=args.seed, policy=args.policy,
                           workspace=args.workspace, backend=args.backend)
        good = summary["same_events"] and summary["f3_contacts"] == 0
    print(json.dumps({k: v for k, v in summary.items() if k not in ("rows", "config")}))
    if summary.get("interrupted"):
        return fail(f"{summary['interrupted'].lower()}: interrupted after {len(summary['rows'])} of "
                    f"{args.parity} scenarios; the partial comparison is in {args.out}",
                    interrupted_exit(summary["interrupted"]))
    if summary["failed"]:
        return fail(f"fault: {summary['failed']}; the scenarios done before it ({len(summary['rows'])} of "
                    f"{args.parity}) are compared in {args.out}")
    return 0 if good else fail(f"parity failed: event mismatches in scenarios {summary['event_mismatches']}, "
                               f"see {args.out}")
