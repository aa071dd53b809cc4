"""The slim install (``pip install .``, no extras) in a fresh venv: exactly marsnav, numpy and
PyYAML; nothing heavy importable; the deployed nodes' path runs one control cycle.

The test runs docs/ROS.md's block as it stands (``python3 -m venv``, ``pip install``, then
``scripts/check_slim_install.py`` in the new venv), so the documented steps are the tested ones.
pip resolves the real dependencies (no ``--no-deps``): the venv's distributions are what
``pip install .`` brings. Slow (a venv and a wheel build, about a minute here): ``make test-slow``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from marsnav.sim.dart import BUILT_LIBRARY

ROOT = Path(__file__).resolve().parents[1]
MARKER = "<!-- tests/test_install.py runs this block -->"
HEAVY = ("torch", "stable_baselines3", "mujoco", "ray", "gymnasium", "scipy", "matplotlib")


def check_script():
    """scripts/check_slim_install.py as a module (in this, the full, install)."""
    path = ROOT / "scripts" / "check_slim_install.py"
    spec = importlib.util.spec_from_file_location("check_slim_install", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def documented_block() -> str:
    text = (ROOT / "docs" / "ROS.md").read_text(encoding="utf-8")
    found = re.search(re.escape(MARKER) + r"\s*```bash\n(.*?)```", text, re.S)
    assert found, f"docs/ROS.md has no fenced block after {MARKER}"
    return found.group(1)


def project_copy(destination: Path) -> Path:
    """What ``pip install .`` builds from (pyproject.toml, README.md, LICENSE, marsnav/ with its
    data: the links in marsnav/_data are copied as the files they point at; native/dart_plant, the
    CMake project the build compiles into the package), in a directory of its own: pip builds in
    the source tree, and a stale ``build/`` would leak into the wheel."""
    destination.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, destination / name)
    shutil.copytree(ROOT / "marsnav", destination / "marsnav", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "native" / "dart_plant", destination / "native" / "dart_plant",
                    ignore=shutil.ignore_patterns("build"))
    return destination


@pytest.mark.slow
def test_slim_install_holds_only_numpy_and_pyyaml_and_runs_the_node_path(tmp_path) -> None:
    venv = tmp_path / "venv"
    env = {key: value for key, value in os.environ.items()
           if key not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "PIP_REQUIRE_VIRTUALENV")}
    env.update(VENV=str(venv), SRC=str(project_copy(tmp_path / "src")), PIP_DISABLE_PIP_VERSION_CHECK="1")
    dart_built = BUILT_LIBRARY.is_file()
    if dart_built:  # the sim node's DART backend must run without MuJoCo too
        env["MARSNAV_DART_LIBRARY"] = str(BUILT_LIBRARY)
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", documented_block()], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["distributions"] == ["marsnav", "numpy", "pyyaml"]
    assert Path(report["marsnav"]).resolve().is_relative_to(venv.resolve())  # the install, not the tree
    assert {"marsnav.deploy.motion", "marsnav.deploy.params", "marsnav.telemetry.log"} <= set(report["node_imports"])
    assert report["cycle"]["policy"] == "NumpyMLPPolicy"  # models/ppo_cbf.npz, not the fallback
    if dart_built:  # 1 s at 0.5 m/s from rest, ramped at 1 m/s²
        assert report["dart"]["moved_m"] == pytest.approx(0.375, abs=0.01)
    # The same cycle as the full install computes here, to the bit.
    assert report["cycle"] == check_script().one_cycle(ROOT / "models" / "ppo_cbf.npz", ROOT / "sdf" / "mars_world.sdf")
    # And independently of the script: each heavy package fails to import in that venv.
    for name in HEAVY:
        probe = subprocess.run([str(venv / "bin" / "python"), "-c", f"import {name}"], cwd=tmp_path,
                               capture_output=True, text=True, timeout=120)
        assert probe.returncode != 0 and "ModuleNotFoundError" in probe.stderr, name
