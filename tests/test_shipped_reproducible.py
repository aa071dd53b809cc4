"""Shipped means reproducible: each policy in ``models/`` is what its documented command trains.

Each test runs the ``marsnav train …  # = NAME`` line of ``models/README.md`` as a user would
(a fresh process, the defaults), exports the model with ``marsnav export`` (``marsnav.cli.main``
in the test's process) and compares the actor's weights hash with the shipped
``models/NAME.json``. A change to the numerics of training
(the env, the loop, the filter, the reward, a dependency) fails here until someone re-ships on
purpose (``python -m marsnav.policy.ship``, models/README.md). Each takes 30–60 s; they run
beside the rest of the suite under xdist.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from support import MODELS_DIR, documented_training

from marsnav.cli import main

pytest.importorskip("stable_baselines3")


@pytest.mark.long
@pytest.mark.parametrize("name", sorted(documented_training()))
def test_the_documented_command_trains_the_shipped_weights(name: str, tmp_path: Path, capsys) -> None:
    arguments = documented_training()[name]
    runs = tmp_path / "runs"
    marsnav = [sys.executable, "-m", "marsnav"]
    trained = subprocess.run([*marsnav, "train", *arguments, "--runs-dir", str(runs), "--no-progress-bar"],
                             capture_output=True, text=True, cwd=tmp_path, timeout=900)
    assert trained.returncode == 0, trained.stderr[-2000:]
    model = json.loads(trained.stdout.strip().splitlines()[-1])["model"]
    npz = tmp_path / f"{name}.npz"
    # In this process: a fresh one would spend seconds importing torch and SB3 again to read the
    # weights, which training alone shapes.
    assert main(["export", model, "--out", str(npz)]) == 0, capsys.readouterr().err[-2000:]
    retrained = json.loads(npz.with_suffix(".json").read_text())["integrity"]["weights_sha256"]
    shipped = json.loads((MODELS_DIR / f"{name}.json").read_text())["integrity"]["weights_sha256"]
    assert retrained == shipped, (f"`marsnav train {' '.join(arguments)}` now trains weights {retrained[:12]}…, "
                                  f"models/{name}.json ships {shipped[:12]}…: re-ship on purpose (models/README.md)")
