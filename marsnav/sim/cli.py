"""``marsnav sim --world PATH --policy PATH --out DIR``: one closed-loop episode in physics (F2),
without ROS: policy → safety filter → heading controller → DiffDrive at 1 Hz. Writes the
per-step TXT log, the three plots, an MP4 video and a JSON summary.

The system configuration is ``--config``, else the one the policy was trained with; ``--filter``
overrides its filter mode. The world must match it (:func:`marsnav.sdf.check.check_world`:
boulder radius, DiffDrive limits, pose rate, start, target and gaps): a world that does not is a
configuration error (exit 2) and nothing is driven. Exit 1 when the episode ends in a
collision, out of bounds or a timeout (the log, plots and summary are written all the same).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from marsnav.cli import UsageError, output_dir, positive_float, positive_int
from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.interfaces import Policy
from marsnav.policy.loading import load_policy
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.sim.plant import PHYSICS_ENGINES
from marsnav.system.config import FILTER_MODES, SystemConfig
from marsnav.system.io import resolve_config

FILTER_CHOICES = ("auto",) + FILTER_MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", type=Path, default=SHIPPED_WORLD,
                        help=f"SDF world file (default: the shipped {SHIPPED_WORLD.name})")
    parser.add_argument("--policy", required=True,
                        help="exported .npz (or its .json), an SB3 .zip, or 'straight' for the "
                             "straight-line baseline")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--physics", choices=PHYSICS_ENGINES, default="mujoco",
                        help="physics engine: MuJoCo, or Gazebo's own DART through ign-physics")
    parser.add_argument("--filter", choices=FILTER_CHOICES, default="auto",
                        help="auto: the configuration's filter; none; assignment: guard the env's "
                             "clearance rule exactly; deployment: guard the physical footprint")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4")
    parser.add_argument("--frames-per-cycle", type=positive_int, default=2,
                        help="video frames per simulated second")
    parser.add_argument("--fps", type=positive_float, default=10.0, help="video playback rate")
    parser.add_argument("--size", type=video_size, default=(640, 480),
                        help="video size WIDTHxHEIGHT (16x16 to 1280x960)")


def policy_and_config(spec: str, config_path: Path | None, filter_mode: str) -> tuple[Policy, SystemConfig]:
    """``straight`` → the straight-line baseline, else :func:`marsnav.policy.load_policy`; and
    the configuration to run it with."""
    if spec == "straight":
        policy: Policy = StraightLinePolicy()
        config = resolve_config(config_path)
    else:
        loaded = load_policy(Path(spec))
        policy, config = loaded, resolve_config(config_path, loaded.config)
    if filter_mode != "auto":
        config = config.replace(**{"filter.mode": filter_mode})
    return policy, config


def video_size(text: str) -> tuple[int, int]:
    """argparse ``type=``: ``WIDTHxHEIGHT`` within 16x16 .. 1280x960."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like 640x480, got {text!r}") from None
    if not (16 <= width <= 1280 and 16 <= height <= 960):
        raise argparse.ArgumentTypeError(f"{text} is outside 16x16 .. 1280x960")
    return width, height


def run(args: argparse.Namespace) -> int:
    from marsnav.sim.episode import WorldMismatchError, run_episode

    output_dir(args.out)
    if not args.world.is_file():
        raise FileNotFoundError(f"world file {args.world} does not exist; write one with `marsnav world`")
    policy, config = policy_and_config(args.policy, args.config, args.filter)
    try:
        summary = run_episode(args.world, policy, args.out, config, physics=args.physics,
                              video=not args.no_video, frames_per_cycle=args.frames_per_cycle,
                              fps=args.fps, size=args.size)
    except WorldMismatchError as error:
        raise UsageError(f"{error}") from None
    print(json.dumps({k: v for k, v in summary.items() if k not in ("contact_events", "config")}))
    if summary["event"] != "reached_target":
        print(f"marsnav sim: the episode ended in {summary['event']} after {summary['cycles']} cycles "
              f"(wrote {args.out}/summary.json)", file=sys.stderr)
        return 1
    return 0
