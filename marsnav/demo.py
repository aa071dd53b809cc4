"""``marsnav demo`` (what ``make demo`` runs): the whole pipeline on the embedded defaults.

Stages, each writing into ``--out`` (default ``demo_output/``):

1. ``episodes.png`` — the assignment's policy ``ppo_cbf`` with its safety filter beside the
   straight-line baseline on the same seeded scenarios (F0).
2. ``campaign/`` — a Monte Carlo campaign: the baselines and every shipped policy, filter off and
   on, at F0 and F1, with confidence bounds (``marsnav verify`` with its default policies).
3. ``physics/`` — one closed-loop episode of the deployed policy ``ppo_cbf_f1`` in the MuJoCo
   physics built from the shipped SDF world (F2, no ROS): per-step log, plots, video.
4. ``deploy/`` — the same world through the real ROS 2 graph (three processes over DDS, lockstep):
   the assignment's deliverables (``rover_log.txt``, the three plots, ``rover.mp4``).
5. ``REPORT.md`` — the report, generated from the models, the campaign and the deployment.

The defaults are the policies and the world that ship with the package (:mod:`marsnav.resources`;
``models/`` and ``sdf/`` in the checkout, whose ``results/`` holds the full-scale campaigns), so
``marsnav demo`` runs the same from any directory; it recomputes everything but the training (``marsnav train`` takes a few minutes per policy).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from marsnav import resources
from marsnav.cli import main as marsnav
from marsnav.cli import output_dir
from marsnav.compose import rollout
from marsnav.compose.episode import run_episode
from marsnav.controllers import StraightLinePolicy
from marsnav.deploy.orchestrator import run_deployment
from marsnav.env import Event, sample_scenarios
from marsnav.env.render import MapRenderer
from marsnav.policy import load_policy
from marsnav.system.io import resolve_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("demo_output"), help="output folder")
    parser.add_argument("--seed", type=int, default=2026, help="scenario seed of the campaign and pictures")
    parser.add_argument("--episodes", type=int, default=2000, help="campaign episodes per row")
    parser.add_argument("--policy", type=Path, default=None,
                        help="the exported policy to deploy (default: the shipped one trained for "
                             f"deployment, {resources.DEPLOYED_POLICY})")
    parser.add_argument("--f0-policy", type=Path, default=None,
                        help=f"the exported policy of the F0 pictures (default: the shipped "
                             f"assignment's, {resources.ASSIGNMENT_POLICY})")
    parser.add_argument("--world", type=Path, default=None,
                        help="the SDF world of the physics episode and the ROS deployment (default: "
                             "the shipped one)")


def episodes_stage(out: Path, policy_path: Path, seed: int) -> dict[str, Any]:
    """Four scenarios side by side: the straight line (no filter) against ppo_cbf + its filter."""
    import imageio.v3 as iio

    policy = load_policy(policy_path)
    config = resolve_config(None, policy.config)  # a policy's metadata may only add conservatism
    scenarios = sample_scenarios(np.random.default_rng(seed), 4, config.env)
    rows = []
    unfiltered = config.replace(**{"filter.mode": "none"})
    for name, pol, run_config, radius in (
            ("straight line, no filter", StraightLinePolicy(), unfiltered, config.env.guarded_radius_m),
            ("ppo_cbf + filter", policy, config, config.derived.guarded_radius_m)):
        batch = rollout("F0", pol, scenarios, run_config, record_trajectories=True)
        renderer = MapRenderer(config.env, size_px=400, guarded_radius_m=radius)
        try:
            rows.append(np.concatenate([
                renderer.draw(scenarios[i], batch.trajectories[i], steps=int(batch.steps[i]),
                              title=f"{name}: {Event(int(batch.event[i])).label} ({int(batch.steps[i])} s)")
                for i in range(len(scenarios))], axis=1))
        finally:
            renderer.close()
    path = out / "episodes.png"
    iio.imwrite(path, np.concatenate(rows, axis=0))
    return {"picture": str(path)}


def campaign_stage(out: Path, seed: int, episodes: int) -> dict[str, Any]:
    campaign = out / "campaign"
    code = marsnav(["verify", "--fidelity", "F0", "F1", "--filter", "off", "on", "--episodes", str(episodes),
                    "--seed", str(seed), "--out", str(campaign), "--resume"])
    if code:
        raise RuntimeError(f"marsnav verify exited with {code}")
    summary = json.loads((campaign / "summary.json").read_text())
    print((campaign / "table.md").read_text())
    return {"summary": str(campaign / "summary.json"), "rows": len(summary.get("rows", []))}


def physics_stage(out: Path, world: Path, policy_path: Path) -> dict[str, Any]:
    policy = load_policy(policy_path)
    return run_episode(world, policy, out / "physics", resolve_config(None, policy.config), video=True).to_dict()


def deploy_stage(out: Path, world: Path, policy_path: Path) -> dict[str, Any]:
    return run_deployment(world, policy_path, out / "deploy").to_dict()


def report_stage(out: Path) -> dict[str, Any]:
    report = out / "REPORT.md"
    code = marsnav(["report", "--out", str(report), "--results", str(out / "campaign"),
                    "--deploy", str(out / "deploy")])
    if code:
        raise RuntimeError(f"marsnav report exited with {code}")
    return {"report": str(report)}


def run(args: argparse.Namespace) -> int:
    out: Path = output_dir(args.out).resolve()  # one line naming --out (exit 2) if unusable
    # The shipped defaults (resources.MissingData names one the install lacks: exit 1).
    args.policy = args.policy or resources.shipped_policy(resources.DEPLOYED_POLICY)
    args.f0_policy = args.f0_policy or resources.shipped_policy(resources.ASSIGNMENT_POLICY)
    args.world = args.world or resources.shipped_world("harmonic")
    for flag, required in (("--policy", args.policy), ("--f0-policy", args.f0_policy), ("--world", args.world)):
        if not required.is_file():
            raise FileNotFoundError(f"{flag} {required} does not exist")
    stages = [
        ("episodes", lambda: episodes_stage(out, args.f0_policy, args.seed)),
        ("campaign", lambda: campaign_stage(out, args.seed, args.episodes)),
        ("physics", lambda: physics_stage(out, args.world, args.policy)),
        ("deploy", lambda: deploy_stage(out, args.world, args.policy)),
        ("report", lambda: report_stage(out)),
    ]
    summary: dict[str, Any] = {}
    for name, stage in stages:
        print(f"== demo: {name} ==", flush=True)
        start = time.perf_counter()
        summary[name] = stage()
        summary[name + "_wall_time_s"] = round(time.perf_counter() - start, 1)
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    print("== demo: done ==")
    for name in ("physics", "deploy"):
        episode = summary[name]
        contacts = episode["contacts"]  # a count (physics) or the list of contact events (deploy)
        contacts = len(contacts) if isinstance(contacts, list) else contacts
        print(f"{name:8s} {episode['event']} in {episode['cycles']} cycles, "
              f"{contacts} rover-boulder contacts, "
              f"closest boulder edge {episode['min_clearance_m']:.2f} m")
    print(f"campaign {summary['campaign']['summary']}")
    print(f"report   {summary['report']['report']}")
    print(f"all outputs in {out} (summary.json lists them)")
    return 0
