"""Copy a finished training run into ``models/`` with everything a user needs beside it.

``python -m marsnav.policy.ship RUN_DIR NAME [--models-dir models] [--episodes 10000] [--seed S]``
writes, for ``NAME`` (e.g. ``ppo_cbf``):

* ``NAME.zip``        the SB3 model (``model.save``), with its metadata inside;
* ``NAME.npz``/``.json`` the torch-free deployment form (``marsnav export``);
* ``NAME.train.json`` the run's ``settings.json`` (the exact training configuration);
* ``NAME.curve.png``  the training curve;
* ``NAME.eval.json``  ``marsnav evaluate`` summaries on held-out scenarios: F0 and F1 with the
  policy's own filter (when it has one) and F0 without a filter (F1 with and without the filter
  for a policy that reads its heading), each with the command that reproduces it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from marsnav.env.observation import reads_heading
from marsnav.policy.evaluation import held_out
from marsnav.policy.export import export_policy
from marsnav.policy.loading import load_policy
from marsnav.policy.train import plot_training_curve
from marsnav.system.config import SystemConfig
from marsnav.system.io import resolve_config

DEFAULT_EVAL_SEED = 2_026_000
"""Seed of the shipped evaluations' scenarios: not a training seed, not the callback's seed."""


def ship(run_dir: Path, name: str, models_dir: Path, episodes: int, seed: int) -> dict[str, Any]:
    models_dir.mkdir(parents=True, exist_ok=True)
    zip_path = models_dir / f"{name}.zip"
    shutil.copyfile(run_dir / "model.zip", zip_path)
    npz = models_dir / f"{name}.npz"
    export_policy(zip_path, npz)
    shutil.copyfile(run_dir / "settings.json", models_dir / f"{name}.train.json")
    plot_training_curve(run_dir, models_dir / f"{name}.curve.png")

    policy = load_policy(npz)
    config = policy.config if policy.config is not None else SystemConfig()  # which runs to record
    runs = [("F0", "off")]
    if config.filter.mode != "none":
        runs = [("F0", "on"), ("F1", "on"), ("F0", "off")]
    if reads_heading(policy.observation_names):  # F0 has no heading: its plant is F1
        runs = [("F1", "on"), ("F1", "off")]
    evaluations: dict[str, Any] = {}
    for fidelity, mode in runs:
        # What the recorded `marsnav evaluate` command runs: the defaults, which the policy's
        # training configuration may only tighten (resolve_config), or no filter at all.
        run_config = resolve_config(None, policy.config, None if mode == "on" else "none", str(npz))
        result = held_out(policy, run_config, episodes, seed, fidelity)
        result["command"] = (f"marsnav evaluate --policy {npz} --episodes {episodes} --seed {seed} "
                             f"--filter {mode} --fidelity {fidelity}")
        evaluations[f"{fidelity}_filter_{mode}"] = result
    summary = {"name": name, "source_run": run_dir.name,
               "training_wall_time_s": policy.metadata.get("training", {}).get("wall_time_s"),
               "evaluations": evaluations}
    (models_dir / f"{name}.eval.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marsnav.policy.ship", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("name")
    parser.add_argument("--models-dir", type=Path, default=Path("models"))
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=DEFAULT_EVAL_SEED)
    args = parser.parse_args(argv)
    summary = ship(args.run_dir, args.name, args.models_dir, args.episodes, args.seed)
    print(json.dumps({k: {m: v[m] for m in ("success_rate", "collision_rate", "time_ratio_mean")}
                      for k, v in summary["evaluations"].items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
