"""``marsnav sim --world PATH --policy PATH --out DIR``: one closed-loop episode in the MuJoCo
physics (F2), without ROS: policy → safety filter → heading controller → DiffDrive at 1 Hz.
Writes the per-step TXT log, the three plots, an MP4 video and a JSON summary."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

DEFAULT_WORLD = Path(__file__).resolve().parents[2] / "sdf" / "mars_world.sdf"
FILTER_CHOICES = ("auto", "none", "assignment", "deployment")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", type=Path, default=DEFAULT_WORLD,
                        help=f"SDF world file (default: the shipped {DEFAULT_WORLD.name})")
    parser.add_argument("--policy", required=True,
                        help="exported .npz (or its .json), an SB3 .zip, or 'straight' for the "
                             "straight-line baseline")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--filter", choices=FILTER_CHOICES, default="auto",
                        help="auto: the filter recorded in the policy's metadata (none for "
                             "'straight'); none; assignment: CBF guarding the assignment's 2 m; "
                             "deployment: CBF guarding the physical footprint (deployment_filter())")
    parser.add_argument("--max-cycles", type=int, default=None, help="time limit in 1 Hz cycles")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4")
    parser.add_argument("--frames-per-cycle", type=int, default=2, help="video frames per simulated second")
    parser.add_argument("--fps", type=float, default=10.0, help="video playback rate")
    parser.add_argument("--size", default="640x480", help="video size WIDTHxHEIGHT (at most 1280x960)")


def load_policy(spec: str) -> Any:
    """``straight`` → :class:`~marsnav.controllers.StraightLinePolicy`; else ``marsnav.policy.load_policy``."""
    if spec == "straight":
        from marsnav.controllers import StraightLinePolicy

        return StraightLinePolicy()
    from marsnav.policy import load_policy as load

    return load(Path(spec))


def make_filter(mode: str, policy: Any) -> Any:
    """The safety filter ``--filter`` names (``None`` for none)."""
    if mode == "none":
        return None
    from marsnav.safety import CBFFilter, deployment_filter

    if mode == "assignment":
        return CBFFilter()
    if mode == "deployment":
        return deployment_filter()
    kwargs = (getattr(policy, "metadata", None) or {}).get("filter")
    return None if kwargs is None else CBFFilter(**kwargs)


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

    policy = load_policy(args.policy)
    safety_filter = make_filter(args.filter, policy)
    summary = run_episode(args.world, policy, args.out, safety_filter=safety_filter,
                          max_cycles=args.max_cycles, video=not args.no_video,
                          frames_per_cycle=args.frames_per_cycle, fps=args.fps, size=_size(args.size))
    print(json.dumps({k: v for k, v in summary.items() if k != "contact_events"}))
    return 0
