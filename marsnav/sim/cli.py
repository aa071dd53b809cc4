"""``marsnav sim --world PATH --policy PATH --out DIR``: one closed-loop episode in physics (F2),
without ROS: policy → safety filter → heading controller → DiffDrive at 1 Hz. Writes the
per-step TXT log, the three plots, the film ``episode.mp4`` (1280x720 at 30 fps, 4x real time,
chase camera with the map inset: ``--size``, ``--fps``, ``--video-speed``, ``--camera``) and a
JSON summary.

The system configuration is the user's (``--config``, else the defaults: the deployment filter),
which the policy's training configuration may only make more conservative
(:func:`marsnav.system.io.resolve_config`); ``--filter`` overrides its filter mode, and
``--filter none`` (the only way to run without a filter) is recorded in the summary (``filter``)
and warned of on stderr. ``--trusted-key``: the policy must be signed by one of these keys
(:mod:`marsnav.policy.signing`). The world must match it (:func:`marsnav.sdf.check.check_world`:
gravity and physics step; every obstacle, by geometry, one of the boulders the filter guards;
the rover within the filter's footprint; DiffDrive limits, pose rate, start, target and gaps):
a world that does not is a configuration error (exit 2) and nothing is driven.
``--allow-unguarded-world`` runs a world whose obstacles or rover the filter does not guard all
the same (a deliberately unsafe world, to study it), with a warning naming each.

Exit 1 when the episode ends in a collision, out of bounds or a timeout, when the rover touched
any obstacle at all (a physical contact is a failed run, whatever the episode's event), or on a
physics fault (a diverging simulation); the last line on stderr says which. The log, plots and
summary are written all the same (up to the fault).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from marsnav import resources
from marsnav.cli import UsageError, one_line, output_dir
from marsnav.compose.episode import LOG_NAME, SUMMARY_NAME, WorldMismatchError, run_episode
from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.interfaces import Policy
from marsnav.policy.loading import load_policy
from marsnav.policy.signing import add_trust_arguments, trusted_keys_of
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.sim.faults import PhysicsFault
from marsnav.sim.film import (
    FILM_FPS,
    FILM_SIZE,
    MAX_FILM_FPS,
    MAX_FILM_SIZE,
    MIN_FILM_SIZE,
    add_film_arguments,
    video_fps,
)
from marsnav.sim.plant import PHYSICS_ENGINES
from marsnav.system.config import FILTER_MODES, SystemConfig
from marsnav.system.io import resolve_config
from marsnav.system.safety_settings import filter_record, unfiltered_warning

FILTER_CHOICES = ("auto",) + FILTER_MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", type=Path, default=SHIPPED_WORLD,
                        help=f"SDF world file (default: the shipped {SHIPPED_WORLD.name})")
    parser.add_argument("--policy", default=None,
                        help="exported .npz (or its .json), an SB3 .zip, or 'straight' for the "
                             "straight-line baseline (default: the shipped policy trained for "
                             "deployment, ppo_cbf_f1)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--physics", choices=PHYSICS_ENGINES, default="mujoco",
                        help="physics engine: MuJoCo, or Gazebo's own DART through ign-physics")
    parser.add_argument("--filter", choices=FILTER_CHOICES, default="auto",
                        help="auto: the configuration's filter (--config or the defaults, made no weaker "
                             "by the policy's); none: no filter (said in the summary and on stderr); "
                             "assignment: guard the env's clearance rule exactly; deployment: guard the "
                             "physical footprint")
    parser.add_argument("--no-video", action="store_true", help="skip the film (episode.mp4)")
    parser.add_argument("--fps", type=video_fps, default=FILM_FPS,
                        help=f"film frames per second (default {FILM_FPS:g}, at most {MAX_FILM_FPS:g})")
    parser.add_argument("--size", type=video_size, default=FILM_SIZE,
                        help=f"film size WIDTHxHEIGHT (default {FILM_SIZE[0]}x{FILM_SIZE[1]}; "
                             f"{MIN_FILM_SIZE[0]}x{MIN_FILM_SIZE[1]} to {MAX_FILM_SIZE[0]}x{MAX_FILM_SIZE[1]})")
    add_film_arguments(parser)
    parser.add_argument("--allow-unguarded-world", action="store_true",
                        help="run a world holding obstacles (or a rover) the safety filter does not "
                             "guard, e.g. a box or an offset cylinder, to study it: the run reports "
                             "every contact and exits 1 if there is any")
    add_trust_arguments(parser)


def policy_and_config(spec: str, config_path: Path | None, filter_mode: str,
                      trusted_keys: tuple[Path, ...] = ()) -> tuple[Policy, SystemConfig]:
    """``straight`` → the straight-line baseline, else :func:`marsnav.policy.load_policy`
    (signed by one of ``trusted_keys`` when any is given); and the configuration to run it with
    (:func:`marsnav.system.io.resolve_config`, ``filter_mode`` ``auto``: no override)."""
    explicit = None if filter_mode == "auto" else filter_mode
    if spec == "straight":
        return StraightLinePolicy(), resolve_config(config_path, None, explicit)
    loaded = load_policy(Path(spec), trusted_keys)
    return loaded, resolve_config(config_path, loaded.config, explicit, spec)


def video_size(text: str) -> tuple[int, int]:
    """argparse ``type=``: ``WIDTHxHEIGHT`` within :data:`MIN_FILM_SIZE` .. :data:`MAX_FILM_SIZE`."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like 1280x720, got {text!r}") from None
    (w0, h0), (w1, h1) = MIN_FILM_SIZE, MAX_FILM_SIZE
    if not (w0 <= width <= w1 and h0 <= height <= h1):
        raise argparse.ArgumentTypeError(f"{text} is outside {w0}x{h0} .. {w1}x{h1}")
    return width, height


def _say(message: str) -> None:
    print(one_line(f"marsnav sim: {message}"), file=sys.stderr, flush=True)


def verdict(summary: dict) -> str | None:
    """What went wrong in an episode's summary, as its last line says it (None: nothing did)."""
    problems = []
    if summary["event"] != "reached_target":
        problems.append(f"the episode ended in {summary['event']} after {summary['cycles']} cycles")
    if summary["contacts"]:
        touched = sorted({e["boulder"] for e in summary["contact_events"]})
        first = summary["contact_events"][0]
        plural = "s" if summary["contacts"] != 1 else ""
        problems.append(f"the rover touched {', '.join(touched)} ({summary['contacts']} contact{plural}, "
                        f"the first at {first['time_s']:.2f} s by its {first['link']}): a run with a "
                        "contact fails")
    return "; ".join(problems) if problems else None


def run(args: argparse.Namespace) -> int:
    output_dir(args.out)
    if not args.world.is_file():
        raise FileNotFoundError(f"world file {args.world} does not exist; write one with `marsnav world`")
    if args.policy is None:
        args.policy = str(resources.shipped_policy(resources.DEPLOYED_POLICY))
    policy, config = policy_and_config(args.policy, args.config, args.filter, trusted_keys_of(args))
    warning = unfiltered_warning("marsnav sim", config)
    if warning:
        print(warning, file=sys.stderr)
    try:
        summary = run_episode(args.world, policy, args.out, config, physics=args.physics,
                              video=not args.no_video, fps=args.fps, size=args.size,
                              video_speed=args.video_speed, camera=args.camera,
                              allow_unguarded=args.allow_unguarded_world)
    except WorldMismatchError as error:
        hint = " (--allow-unguarded-world runs it anyway, as an unsafe world)" if error.unguarded else ""
        raise UsageError(f"{error}{hint}") from None
    except PhysicsFault as error:
        _say(f"physics fault: {error} (the log up to it is {args.out / LOG_NAME})")
        return 1
    for problem in summary.unguarded:
        _say(f"warning: unguarded world (--allow-unguarded-world): {problem}")
    summary = dataclasses.replace(summary, filter=filter_record(config, None if args.filter == "auto" else args.filter))
    summary.write(args.out / SUMMARY_NAME)
    document = summary.to_dict()
    print(json.dumps({k: v for k, v in document.items() if k not in ("contact_events", "config")}))
    problem = verdict(document)
    if problem is not None:  # the last line: what failed
        _say(f"{problem} (wrote {args.out / SUMMARY_NAME})")
        return 1
    return 0
