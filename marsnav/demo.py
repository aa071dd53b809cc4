"""``marsnav demo`` (what ``make demo`` runs): the pipeline on the embedded defaults.

Stages run in order and each writes into ``--out`` (default ``demo_output/``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from marsnav.controllers import StraightLinePolicy
from marsnav.env import DEFAULT_CONFIG, Event, sample_scenarios
from marsnav.env.render import MapRenderer
from marsnav.env.rollout import rollout_f0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("demo_output"), help="output folder")
    parser.add_argument("--seed", type=int, default=2026, help="scenario seed")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per evaluation")


def baseline_stage(out: Path, seed: int, episodes: int) -> dict:
    """The straight-line-to-target controller over seeded scenarios: a picture and a summary."""
    scenarios = sample_scenarios(np.random.default_rng(seed), episodes)
    batch = rollout_f0(StraightLinePolicy(), scenarios, record_trajectories=True)
    renderer = MapRenderer(DEFAULT_CONFIG, size_px=480)
    try:
        frames = [renderer.draw(scenarios[i], batch.trajectories[i], steps=int(batch.steps[i]),
                                title=f"straight line, scenario {i}: {Event(int(batch.event[i])).label}")
                  for i in range(4)]
    finally:
        renderer.close()
    import imageio.v3 as iio

    top, bottom = np.concatenate(frames[:2], axis=1), np.concatenate(frames[2:], axis=1)
    iio.imwrite(out / "straight_line_episodes.png", np.concatenate([top, bottom], axis=0))
    counts = batch.counts()
    return {"policy": "straight_line", "filter": None, "fidelity": "F0", "episodes": episodes,
            "seed": seed, "counts": counts, "success_rate": counts["reached_target"] / episodes}


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    summary = {"baseline": baseline_stage(out, args.seed, args.episodes)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    print(f"demo outputs in {out.resolve()}")
    return 0
