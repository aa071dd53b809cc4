"""Evaluate your own Stable-Baselines3 policy: export the ``.zip`` to the torch-free ``.npz``,
then evaluate it on held-out scenarios, with the safety filter and without (docs/USAGE.md, 1).

    python examples/evaluate_my_sb3_policy.py [MODEL.zip] [--out DIR]

Without MODEL.zip it uses the SB3 model marsnav ships (``ppo_cbf_f1.zip``: trained with
``marsnav train --fidelity F1 --observation heading``); yours must have been trained on the
marsnav env (``marsnav train``, or SB3 on ``marsnav.env.MarsRoverVecEnv``). Needs the ``train``
extra (torch, SB3) for the export only; the ``.npz`` runs on numpy alone.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav import resources
from marsnav.cli import main as marsnav


def run(model: Path, out: Path, episodes: int = 200, seed: int = 4242) -> dict[str, dict]:
    out.mkdir(parents=True, exist_ok=True)
    exported = out / f"{model.stem}.npz"
    # 1. the deployment form: weights (.npz) + metadata (.json: observation layout, training
    #    configuration, SHA-256 seal); `marsnav export` checks numpy against SB3 on random inputs
    if marsnav(["export", str(model), "--out", str(exported)]) != 0:
        raise SystemExit("export failed")
    # 2. held-out scenarios (a seed other than the training seed), at F1 (turn-then-drive), with
    #    the configuration's filter and with none
    results = {}
    for filter_mode in ("on", "none"):
        summary = out / f"evaluate_{filter_mode}.json"
        code = marsnav(["evaluate", "--policy", str(exported), "--episodes", str(episodes), "--seed", str(seed),
                        "--fidelity", "F1", "--filter", filter_mode, "--out", str(summary)])
        results[filter_mode] = {"exit": code, **json.loads(summary.read_text())}
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, nargs="?", default=None, help="SB3 .zip (default: the shipped ppo_cbf_f1.zip)")
    parser.add_argument("--out", type=Path, default=Path("my_policy"))
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    model = args.model or resources.shipped_policy("ppo_cbf_f1", suffix=".zip")
    for mode, result in run(model, args.out, args.episodes).items():
        print(f"filter {mode:4s}: success {result['success_rate']:.3f}, collisions {result['collision_rate']:.3f} "
              f"(exit {result['exit']})")


if __name__ == "__main__":
    main()
