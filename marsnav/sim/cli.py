"""``marsnav sim --world PATH --policy PATH --out DIR``: one closed-loop episode in physics (F2),
without ROS: policy → safety filter → heading controller → DiffDrive at 1 Hz. Writes the
per-step TXT log, the three plots, an MP4 video and a JSON summary.

The system configuration is ``--config``, else the one the policy was trained with; ``--filter``
overrides its filter mode.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.interfaces import Policy
from marsnav.policy.loading import load_policy
from marsnav.sdf.world import SHIPPED_WORLD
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
    parser.add_argument("--physics", choices=("mujoco", "dart"), default="mujoco",
                        help="physics engine: MuJoCo, or Gazebo's own DART through ign-physics")
    parser.add_argument("--filter", choices=FILTER_CHOICES, default="auto",
                        help="auto: the configuration's filter; none; assignment: guard the env's "
                             "clearance rule exactly; deployment: guard the physical footprint")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4")
    parser.add_argument("--frames-per-cycle", type=int, default=2, help="video frames per simulated second")
    parser.add_argument("--fps", type=float, default=10.0, help="video playback rate")
    parser.add_argument("--size", default="640x480", help="video size WIDTHxHEIGHT (at most 1280x960)")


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


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must look like 640x480, got {text!r}") from None
    if not (16 <= width <= 1280 and 16 <= height <= 960):
        raise ValueError(f"--size {text} is outside 16x16 .. 1280x960")
    return width, height


def run(args: argparse.Namespace) -> int:
    from marsnav.sim.episode import run_episode

    policy, config = policy_and_config(args.policy, args.config, args.filter)
    summary = run_episode(args.world, policy, args.out, config, physics=args.physics,
                          video=not args.no_video, frames_per_cycle=args.frames_per_cycle,
                          fps=args.fps, size=_size(args.size))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("contact_events", "config")}))
    return 0
