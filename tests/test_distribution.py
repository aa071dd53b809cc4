"""The distribution, end to end (issue 20's acceptance): build, check, install, run elsewhere.

From a fresh copy of the project: ``python -m build`` makes the sdist and, from it, the wheel
(scikit-build-core: a platform wheel, ``py3-none-linux_x86_64``); ``twine check`` passes both; the
wheel holds the shipped policies, both worlds, the configurations, the ROS package and, where
Debian's ign-physics5 and sdformat12 are installed, the DART plant compiled from the sdist's
``native/dart_plant`` (``marsnav/_native/libmarsnav_dart.so``). Installed into a new venv, with the
working directory outside the checkout (and no checkout on the path), ``marsnav demo`` does every
stage, ``marsnav verify`` lists every shipped policy and ``marsnav sim --physics dart`` runs on
the package's own library (no ``MARSNAV_DART_LIBRARY``). Built where pkg-config finds none of
those packages (``PKG_CONFIG_LIBDIR`` an empty folder), the build succeeds without the library,
saying so, and ``--physics dart`` of that install names the packages to install.

The venv: the wheel is installed with ``--no-deps`` into a fresh venv whose dependencies come from
.venv's site-packages through a ``.pth`` path line (installing ``[all]`` afresh is gigabytes and
minutes); the console scripts of those dependencies that marsnav runs (``colcon``) are written
into the new venv as pip would, so that the ROS package is built and run by the new venv's Python,
importing the installed wheel. Slow (80 to 165 s here, on the shared 2 cores): ``make test-slow``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import time
import zipfile
from pathlib import Path

import pytest

import marsnav
from marsnav import resources

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("marsnav/_data/models/ppo_cbf.npz", "marsnav/_data/models/ppo_cbf.json",
           "marsnav/_data/models/ppo_cbf_f1.npz", "marsnav/_data/models/ppo_cbf_f1.json",
           "marsnav/_data/models/ppo_nofilter.npz", "marsnav/_data/models/ppo_nofilter.json",
           "marsnav/_data/models/ppo_cbf_f1.zip",
           "marsnav/_data/sdf/mars_world.sdf", "marsnav/_data/sdf/mars_world_fortress.sdf",
           "marsnav/_data/configs/assignment.yaml", "marsnav/_data/ros_nodes/config/marsnav.yaml",
           "marsnav/_data/ros_nodes/package.xml", "marsnav/_data/ros_nodes/setup.py",
           "marsnav/_data/ros_nodes/marsnav_ros/motion_command.py",
           "marsnav/_data/ros_nodes/launch/sim.launch.py")
LIBRARY = f"marsnav/{resources.DART_PACKAGE_DIR}/{resources.DART_LIBRARY_NAME}"
DART_STEP = """
from marsnav import resources
from marsnav.sim.dart import load_dart_world
with load_dart_world(resources.shipped_world()) as sim:
    x0, y0, _ = sim.pose()
    sim.apply(0.5, 0.0)
    sim.advance(1.0)
    x1, y1, _ = sim.pose()
print(resources.dart_library(), ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5)
"""


def fresh_copy(destination: Path) -> Path:
    """The project as a user gets it (links in marsnav/_data copied as the files they point at)."""
    destination.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, destination / name)
    shutil.copytree(ROOT / "marsnav", destination / "marsnav", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "tests", destination / "tests", ignore=shutil.ignore_patterns("__pycache__"))
    # the DART plant's CMake project, without the checkout's `make dart` build
    shutil.copytree(ROOT / "native" / "dart_plant", destination / "native" / "dart_plant",
                    ignore=shutil.ignore_patterns("build"))
    return destination


def dart_packages_present() -> bool:
    """Whether pkg-config finds what native/dart_plant builds against (then the wheel has it)."""
    modules = ["ignition-physics5", "ignition-physics5-dartsim", "ignition-plugin1-loader", "sdformat12", "ode"]
    return shutil.which("pkg-config") is not None and subprocess.run(
        ["pkg-config", "--exists", *modules], capture_output=True, timeout=60).returncode == 0


def build(source: Path, dist: Path, *, env: dict[str, str] | None = None) -> tuple[Path, Path, str]:
    """``python -m build`` (the sdist, then the wheel from it): the wheel, the sdist and the log."""
    done = run([sys.executable, "-m", "build", "--outdir", str(dist), str(source)], cwd=source.parent, env=env)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    wheels, sdists = sorted(dist.glob("*.whl")), sorted(dist.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1
    assert wheels[0].name == f"marsnav-{marsnav.__version__}-py3-none-linux_x86_64.whl"  # a platform wheel
    return wheels[0], sdists[0], done.stdout + done.stderr


def run(cmd: list[str], *, cwd: Path, env: dict[str, str] | None = None, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def new_venv(venv: Path, wheel: Path, work: Path) -> dict[str, str]:
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    purelib = Path(sysconfig.get_paths(vars={"base": str(venv), "platbase": str(venv)})["purelib"])
    ours = Path(sysconfig.get_paths()["purelib"])  # .venv's site-packages: the dependencies
    # A path line (not site.addsitedir: .venv's own .pth files, its editable marsnav among them,
    # stay unread), then what the ROS wheels' own .pth does.
    (purelib / "zz_marsnav_test_dependencies.pth").write_text(f"{ours}\nimport ros_wheels_bootstrapper\n")
    python = venv / "bin" / "python"
    done = run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index",
                str(wheel)], cwd=work)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    colcon = venv / "bin" / "colcon"  # the console script `pip install colcon-core` makes
    colcon.write_text(f"#!{python}\nimport sys\nfrom colcon_core.command import main\nsys.exit(main())\n")
    colcon.chmod(0o755)
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", resources.DART_LIBRARY_ENV)}
    env["PATH"] = f"{venv / 'bin'}:{env.get('PATH', '')}"
    env.update(MPLBACKEND="Agg", MUJOCO_GL=os.environ.get("MUJOCO_GL", "osmesa"),
               PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "osmesa"))
    return env


@pytest.mark.slow
def test_the_wheel_installed_elsewhere_runs_every_default_from_another_directory(tmp_path) -> None:
    started = time.perf_counter()
    assert dart_packages_present(), "the DART plant's Debian packages are missing (scripts/debian-packages.txt)"
    source = fresh_copy(tmp_path / "src")
    wheel_file, sdist_file, _ = build(source, tmp_path / "dist")
    checked = run([sys.executable, "-m", "twine", "check", "--strict", str(wheel_file), str(sdist_file)], cwd=tmp_path)
    assert checked.returncode == 0 and checked.stdout.count("PASSED") == 2, checked.stdout + checked.stderr
    with zipfile.ZipFile(wheel_file) as wheel:
        names = set(wheel.namelist())
        metadata = wheel.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert set(SHIPPED) <= names, sorted(set(SHIPPED) - names)
    assert LIBRARY in names  # compiled from the sdist's native/dart_plant
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    with tarfile.open(sdist_file) as sdist:  # the CMake project, not the checkout's build of it
        members = {name.partition("/")[2] for name in sdist.getnames()}
    assert {"native/dart_plant/CMakeLists.txt", "native/dart_plant/src/marsnav_dart.cpp",
            "native/dart_plant/include/marsnav_dart.h", "pyproject.toml"} <= members
    assert not [m for m in members if "/build/" in m or m.endswith(".so")]
    for field in ("License-Expression: MIT", "Requires-Python: >=3.11", "Classifier: Programming Language :: Python :: 3.11",
                  f"Version: {marsnav.__version__}",
                  "Description-Content-Type: text/markdown"):
        assert field in metadata, field

    venv = tmp_path / "venv"
    work = tmp_path / "elsewhere"  # the working directory: no checkout, no models/ or sdf/ here
    work.mkdir()
    env = new_venv(venv, wheel_file, work)
    command = str(venv / "bin" / "marsnav")
    where = run([str(venv / "bin" / "python"), "-c", "import marsnav, marsnav.resources as r; "
                 "print(marsnav.__file__); print(r.data_dir()); print(r.source_checkout())"], cwd=work, env=env)
    module, data, checkout = where.stdout.split()
    assert Path(module).is_relative_to(venv) and Path(data).is_relative_to(venv) and checkout == "None", where.stdout
    version = run([command, "--version"], cwd=work, env=env)
    assert version.stdout.strip() == f"marsnav {marsnav.__version__}"

    # verify: every shipped policy, from the package's models (no --models-dir)
    verified = run([command, "verify", "--episodes", "2000", "--out", "V", "--no-progress"], cwd=work, env=env)
    assert verified.returncode == 0, verified.stdout[-3000:] + verified.stderr[-3000:]
    rows = json.loads((work / "V" / "summary.json").read_text())["rows"]
    policies = {row["policy"] for row in rows}
    assert {"ppo_cbf", "ppo_cbf_f1", "ppo_nofilter", "straight_line", "tangent"} <= policies, policies

    # DART: the package's own library (no MARSNAV_DART_LIBRARY in env), stepping the shipped world
    stepped = run([str(venv / "bin" / "python"), "-c", DART_STEP], cwd=work, env=env)
    assert stepped.returncode == 0, stepped.stdout[-3000:] + stepped.stderr[-3000:]
    library, moved = stepped.stdout.split()
    assert Path(library).is_relative_to(venv) and Path(library).as_posix().endswith(LIBRARY), library
    assert float(moved) == pytest.approx(0.375, abs=0.01)  # 1 s at 0.5 m/s from rest, ramped at 1 m/s²
    sim = run([command, "sim", "--physics", "dart", "--out", "S", "--no-video"], cwd=work, env=env)
    assert sim.returncode == 0, sim.stdout[-3000:] + sim.stderr[-3000:]
    summary = json.loads((work / "S" / "summary.json").read_text())
    assert summary["event"] == "reached_target"

    # demo: every stage, from the shipped defaults
    demo = run([command, "demo", "--out", "D"], cwd=work, env=env, timeout=1500)
    assert demo.returncode == 0, demo.stdout[-3000:] + demo.stderr[-3000:]
    summary = json.loads((work / "D" / "summary.json").read_text())
    assert {"episodes", "campaign", "physics", "deploy", "report"} <= set(summary)
    assert summary["deploy"]["event"] == "reached_target" and summary["physics"]["event"] == "reached_target"
    assert (work / "D" / "deploy" / "rover_log.txt").is_file() and (work / "D" / "REPORT.md").is_file()
    assert "ppo_cbf_f1" in (work / "D" / "REPORT.md").read_text()
    print(f"test_distribution: {time.perf_counter() - started:.0f} s")


@pytest.mark.slow
def test_built_without_ign_physics_the_wheel_installs_and_dart_names_the_packages(tmp_path) -> None:
    """A machine without ign-physics5/sdformat12: pkg-config finds nothing (an empty
    ``PKG_CONFIG_LIBDIR``), so CMake builds nothing and says why; the wheel has no library and
    its ``--physics dart`` says what to install (``marsnav.sim.dart.DartUnavailable``)."""
    empty = tmp_path / "no-pkg-config"
    empty.mkdir()
    build_env = {k: v for k, v in os.environ.items() if k != "PKG_CONFIG_PATH"}
    build_env["PKG_CONFIG_LIBDIR"] = str(empty)
    wheel_file, _, log = build(fresh_copy(tmp_path / "src"), tmp_path / "dist", env=build_env)
    said = " ".join(log.split())
    assert "libmarsnav_dart (the DART physics back end, `--physics dart`) is not built" in said
    assert "not found: ignition-physics5, ignition-physics5-dartsim, ignition-plugin1-loader, sdformat12, ode" in said
    with zipfile.ZipFile(wheel_file) as wheel:
        names = set(wheel.namelist())
    assert LIBRARY not in names and set(SHIPPED) <= names

    work = tmp_path / "elsewhere"
    work.mkdir()
    venv = tmp_path / "venv"
    env = new_venv(venv, wheel_file, work)
    sim = run([str(venv / "bin" / "marsnav"), "sim", "--physics", "dart", "--out", "S", "--no-video"], cwd=work, env=env)
    said = [line for line in sim.stderr.splitlines() if "the DART physics back end is unavailable" in line]
    assert sim.returncode != 0 and len(said) == 1, sim.stderr  # one line, the DartUnavailable
    assert "the installed package has none" in said[0] and "MARSNAV_DART_LIBRARY is not set" in said[0], said
    assert "make dart" in said[0] and all(package in said[0] for package in resources.DART_DEBIAN_PACKAGES), said
    assert not (work / "S" / "summary.json").exists()
