"""The data marsnav ships, and the one place that finds it.

Everything a default needs ships inside the package (``marsnav/_data``, see its docstring) and is
found here with :mod:`importlib.resources`, so every default works from any directory, in an
editable install of a checkout (the checkout's files) as in an installed wheel (its copies).
Nothing in marsnav reads data through a path relative to its source files (``tests/test_package.py``
keeps it so). Each accessor returns a path on disk or raises :class:`MissingData`, a
:class:`FileNotFoundError` whose one line names what is missing and how to get it.

The native DART plant library (``libmarsnav_dart.so``, :func:`dart_library`) is part of a wheel
built where Debian's ign-physics5 and sdformat12 are installed (``marsnav/_native/``, compiled by
the build backend from ``native/dart_plant``); an editable install of a checkout uses the
checkout's ``make dart`` build (``native/dart_plant/build/``), and ``$MARSNAV_DART_LIBRARY``
overrides both. The checked-in results and report (``marsnav report``'s defaults) exist only in a
checkout. :func:`source_checkout` is that checkout when marsnav is an editable install of one
(read from the install's ``direct_url.json``, PEP 610), else ``None``.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.resources
import json
import os
from pathlib import Path
from urllib.parse import unquote, urlparse

DATA_PACKAGE = "marsnav._data"
WORLD_FILES = {"harmonic": "mars_world.sdf", "fortress": "mars_world_fortress.sdf"}
"""The shipped world in each Gazebo flavour (``marsnav world --gazebo``)."""
DEPLOYED_POLICY = "ppo_cbf_f1"
"""The policy trained for deployment (F1, heading in the observation): the default of ``deploy``,
``sim`` and ``demo``."""
ASSIGNMENT_POLICY = "ppo_cbf"
"""The assignment-exact policy (F0)."""
DART_LIBRARY_ENV = "MARSNAV_DART_LIBRARY"
DART_LIBRARY_NAME = "libmarsnav_dart.so"
DART_PACKAGE_DIR = "_native"
"""The folder of the package (``marsnav/_native``) the wheel's build installs the library into."""
DART_BUILD_DIR = "native/dart_plant/build"
DART_DEBIAN_PACKAGES = ("libignition-physics-dev", "libignition-physics5-dartsim-plugin5", "libsdformat-dev")
"""What the library is built against and loads (Debian 12), named wherever it is missing."""
REINSTALL = "the marsnav installation is incomplete: reinstall it (pip install marsnav, or pip install -e . in a checkout)"


class MissingData(FileNotFoundError):
    """Shipped data (or the native library) that a default needs is not there; the message says
    what and how to get it."""


def data_dir() -> Path:
    """The root of the shipped data (``marsnav/_data``), resolved (in a checkout: links resolved
    to the checkout's folders)."""
    # Not files(DATA_PACKAGE): that would import marsnav._data into every process that reads data.
    root = importlib.resources.files("marsnav") / DATA_PACKAGE.rpartition(".")[2]
    path = Path(str(root))
    if not path.is_dir():  # missing, or marsnav imported from a zip archive: data must be files
        raise MissingData(f"package data {DATA_PACKAGE} is not a folder on disk ({root}): {REINSTALL}")
    return path


def _shipped(relative: str, what: str) -> Path:
    path = data_dir() / relative
    if not path.exists():
        raise MissingData(f"{what} not found: {path} ({REINSTALL})")
    return path.resolve()


def models_dir() -> Path:
    """The folder of the shipped policies (``marsnav verify --models-dir``'s default)."""
    return _shipped("models", "the shipped policies' folder")


def shipped_policy(name: str = DEPLOYED_POLICY, suffix: str = ".npz") -> Path:
    """The shipped policy ``name`` (``ppo_cbf_f1``, ``ppo_cbf``, ``ppo_nofilter``): its ``.npz``
    export (whose ``.json`` metadata must be beside it), or with ``suffix=".zip"`` its SB3 model."""
    if suffix not in (".npz", ".zip"):
        raise ValueError(f"suffix must be .npz or .zip, not {suffix!r}")
    path = models_dir() / f"{name}{suffix}"
    if not path.is_file():
        known = ", ".join(p.stem for p in shipped_policies())
        raise MissingData(f"shipped policy {name!r} not found: {path} (shipped: {known})")
    if suffix == ".npz" and not path.with_suffix(".json").is_file():
        raise MissingData(f"the metadata of shipped policy {name!r} is missing: {path.with_suffix('.json')} "
                          f"({REINSTALL})")
    return path


def shipped_policies() -> list[Path]:
    """Every shipped exported policy (``.npz`` with its ``.json``), sorted by name; at least one."""
    found = sorted(p for p in models_dir().glob("*.npz") if p.with_suffix(".json").is_file())
    if not found:
        raise MissingData(f"no shipped policies (.npz with its .json) in {models_dir()} ({REINSTALL})")
    return found


def shipped_world(flavour: str = "harmonic") -> Path:
    """The shipped SDF world (``sample_scenario(default_rng(10))``) for Gazebo ``flavour``."""
    if flavour not in WORLD_FILES:
        raise ValueError(f"Gazebo flavour must be one of {', '.join(WORLD_FILES)}, not {flavour!r}")
    return _shipped(f"sdf/{WORLD_FILES[flavour]}", f"the shipped world ({flavour})")


def shipped_config(name: str) -> Path:
    """A shipped configuration file by name (``assignment`` or ``assignment.yaml``)."""
    file = name if name.endswith((".yaml", ".yml", ".json")) else f"{name}.yaml"
    configs = _shipped("configs", "the shipped configuration folder")
    path = configs / file
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in configs.glob("*.yaml")))
        raise MissingData(f"shipped configuration {name!r} not found: {path} (shipped: {known})")
    return path


def ros_package_source() -> Path:
    """The source of the ROS 2 package ``marsnav_ros`` (what colcon builds; its ``setup.py``
    installs the worlds and policies from ``../sdf`` and ``../models`` beside it)."""
    return _shipped("ros_nodes/package.xml", "the ROS package marsnav_ros").parent


def ros_parameters_file() -> Path:
    """The ROS parameters file of every node (``ros_nodes/config/marsnav.yaml``)."""
    return _shipped("ros_nodes/config/marsnav.yaml", "the ROS parameters file")


@functools.cache
def source_checkout() -> Path | None:
    """The checkout marsnav is an editable install of (``pip install -e .``, as ``make`` does),
    else ``None`` (an installed wheel, or marsnav imported from elsewhere than that checkout)."""
    imported = Path(str(importlib.resources.files("marsnav"))).resolve()
    # Every marsnav distribution on the path: run from the checkout, its own marsnav.egg-info
    # (from a build) comes first and records no install.
    for dist in importlib.metadata.distributions(name="marsnav"):
        text = dist.read_text("direct_url.json")
        if not text:
            continue
        info = json.loads(text)
        url = urlparse(info.get("url", ""))
        if info.get("dir_info", {}).get("editable") and url.scheme == "file":
            root = Path(unquote(url.path)).resolve()
            if imported == root / "marsnav":
                return root
    return None


def packaged_dart_library() -> Path:
    """Where a wheel holds the DART plant (``marsnav/_native/libmarsnav_dart.so``; a wheel built
    without ign-physics5/sdformat12 has none, and neither has a checkout)."""
    return Path(str(importlib.resources.files("marsnav"))) / DART_PACKAGE_DIR / DART_LIBRARY_NAME


def checkout_dart_library() -> Path | None:
    """Where ``make dart`` builds the DART plant in the checkout, or ``None`` outside one."""
    root = source_checkout()
    return None if root is None else root / DART_BUILD_DIR / DART_LIBRARY_NAME


def dart_library() -> Path:
    """The native DART plant library, the first of: ``$MARSNAV_DART_LIBRARY``; the installed
    package's (:func:`packaged_dart_library`, what ``pip install`` compiled where the Debian
    packages are); the checkout's build (:func:`checkout_dart_library`, ``make dart``, for an
    editable install). Else :class:`MissingData` says what to install or build."""
    override = os.environ.get(DART_LIBRARY_ENV)
    if override:
        path = Path(override)
        if not path.is_file():
            raise MissingData(f"{DART_LIBRARY_ENV}={override} does not exist")
        return path
    packaged = packaged_dart_library()
    if packaged.is_file():
        return packaged
    built = checkout_dart_library()
    if built is not None and built.is_file():
        return built
    where = (f"{built} is not built (run `make dart` in {source_checkout()})" if built is not None else
             f"the installed package has none ({packaged}: it was built where ign-physics5 and "
             f"sdformat12 were missing) and {DART_LIBRARY_ENV} is not set (install the Debian packages "
             f"{' '.join(DART_DEBIAN_PACKAGES)}, then reinstall marsnav from its sdist or a checkout, "
             f"whose build compiles it; or build it in a marsnav checkout with `make dart` and set "
             f"{DART_LIBRARY_ENV} to its {DART_BUILD_DIR}/{DART_LIBRARY_NAME})")
    raise MissingData(f"the DART plant library {DART_LIBRARY_NAME} was not found: {where}")
