"""A package, not a checkout: every default reads shipped data through marsnav.resources.

* no module of ``marsnav`` finds anything through its own location (``__file__``, ``parents[``):
  data is package data, found with importlib.resources (``marsnav/resources.py``);
* every accessor of ``marsnav.resources`` finds what ships (both worlds, every policy with its
  metadata, the configurations, the ROS package and its parameters file) and, when it is not
  there, raises ``MissingData`` naming it;
* the package data declared in ``pyproject.toml`` covers every file the accessors hand out, and
  the one version is the one ``marsnav --version`` prints;
* the DART plant library is found in order (``$MARSNAV_DART_LIBRARY``, the installed package's
  ``marsnav/_native/``, the checkout's ``make dart`` build), and the build that compiles it into
  the wheel (``native/dart_plant`` through scikit-build-core) builds nothing, and says why,
  where ign-physics5/sdformat12 are missing; the editable install compiles nothing and imports
  the checkout's own folders.

The wheel itself, installed elsewhere and run from another directory, with and without the DART
plant, is tests/test_distribution.py (slow).
"""

from __future__ import annotations

import fnmatch
import importlib.resources
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

import marsnav
from marsnav import resources

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "marsnav"
LOCATION_LOOKUP = re.compile(r"__file__|\.parents\[")


def _python_files() -> list[Path]:
    # marsnav/_data holds links to the checkout's data folders (ros_nodes/ has its own rules)
    return sorted(p for p in PACKAGE.rglob("*.py") if "_data" not in p.relative_to(PACKAGE).parts)


def test_no_module_finds_anything_through_its_own_location():
    offenders = [f"{path.relative_to(REPO)}:{number}: {line.strip()}"
                 for path in _python_files()
                 for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
                 if LOCATION_LOOKUP.search(line)]
    assert len(_python_files()) > 50  # the walk saw the package
    assert offenders == [], "use marsnav.resources (importlib.resources) instead:\n" + "\n".join(offenders)


def test_the_pattern_catches_what_the_package_used_to_do():
    for line in ('ROOT = Path(__file__).resolve().parents[2]', 'PACKAGE_DIR = Path(marsnav.__file__)',
                 'REPO_ROOT = HERE.parents[1] / "models"'):
        assert LOCATION_LOOKUP.search(line), line
    assert not LOCATION_LOOKUP.search('path = resources.shipped_world("harmonic")')


def test_every_accessor_finds_what_ships():
    data = resources.data_dir()
    assert data.is_dir()
    names = [p.stem for p in resources.shipped_policies()]
    assert names == ["ppo_cbf", "ppo_cbf_f1", "ppo_nofilter"]
    for name in names:
        npz = resources.shipped_policy(name)
        assert npz.is_file() and npz.with_suffix(".json").is_file() and npz.parent == resources.models_dir()
        assert resources.shipped_policy(name, suffix=".zip").is_file()
    assert resources.shipped_policy() == resources.models_dir() / f"{resources.DEPLOYED_POLICY}.npz"
    for flavour in ("harmonic", "fortress"):
        world = resources.shipped_world(flavour)
        assert world.name == resources.WORLD_FILES[flavour] and "<sdf" in world.read_text(encoding="utf-8")
    assert resources.shipped_config("assignment") == resources.shipped_config("assignment.yaml")
    assert (resources.ros_package_source() / "package.xml").is_file()
    assert resources.ros_parameters_file() == resources.ros_package_source() / "config" / "marsnav.yaml"


def test_an_editable_install_reads_the_checkouts_files():
    """``make`` installs with ``pip install -e .``: the data are the checkout's own folders."""
    # a real folder (scikit-build-core's inplace mode), not a redirecting finder's MultiplexedPath
    assert importlib.resources.files("marsnav") == PACKAGE and isinstance(importlib.resources.files("marsnav"), Path)
    assert resources.source_checkout() == REPO
    assert resources.models_dir() == REPO / "models"
    assert resources.shipped_world() == REPO / "sdf" / "mars_world.sdf"
    assert resources.ros_package_source() == REPO / "ros_nodes"
    assert resources.shipped_config("assignment") == REPO / "configs" / "assignment.yaml"


def test_what_is_not_shipped_is_an_error_naming_it(tmp_path, monkeypatch):
    with pytest.raises(resources.MissingData, match=r"shipped policy 'nope' not found: .*nope\.npz .*ppo_cbf_f1"):
        resources.shipped_policy("nope")
    with pytest.raises(resources.MissingData, match=r"shipped configuration 'nope' not found.*assignment"):
        resources.shipped_config("nope")
    with pytest.raises(ValueError, match="harmonic, fortress"):
        resources.shipped_world("classic")
    # An install without its data (or without one file of it): each accessor names what is missing.
    empty = tmp_path / "_data"
    (empty / "models").mkdir(parents=True)
    monkeypatch.setattr(resources, "data_dir", lambda: empty)
    with pytest.raises(resources.MissingData, match=r"no shipped policies .* in .*models"):
        resources.shipped_policies()
    with pytest.raises(resources.MissingData, match=r"the shipped world \(fortress\) not found: .*mars_world_fortress\.sdf"):
        resources.shipped_world("fortress")
    with pytest.raises(resources.MissingData, match=r"the ROS parameters file not found: .*marsnav\.yaml"):
        resources.ros_parameters_file()
    with pytest.raises(resources.MissingData, match=r"the ROS package marsnav_ros not found"):
        resources.ros_package_source()
    (empty / "models" / "ppo_cbf_f1.npz").write_bytes(b"")
    with pytest.raises(resources.MissingData, match=r"metadata of shipped policy 'ppo_cbf_f1' is missing"):
        resources.shipped_policy("ppo_cbf_f1")


def test_the_dart_library_is_looked_up_through_the_environment_and_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setenv(resources.DART_LIBRARY_ENV, str(tmp_path / "libnone.so"))
    with pytest.raises(resources.MissingData, match=r"MARSNAV_DART_LIBRARY=.*libnone\.so does not exist"):
        resources.dart_library()
    built = tmp_path / resources.DART_LIBRARY_NAME
    built.write_bytes(b"")
    monkeypatch.setenv(resources.DART_LIBRARY_ENV, str(built))
    assert resources.dart_library() == built
    monkeypatch.delenv(resources.DART_LIBRARY_ENV)
    monkeypatch.setattr(resources, "checkout_dart_library", lambda: None)  # an installed wheel
    monkeypatch.setattr(resources, "packaged_dart_library", lambda: tmp_path / "_native" / "libmarsnav_dart.so")
    with pytest.raises(resources.MissingData) as error:  # ... built without the Debian packages
        resources.dart_library()
    message = str(error.value)
    assert re.search(r"the installed package has none \(.*_native/libmarsnav_dart\.so: it was built where "
                     r"ign-physics5 and sdformat12 were missing\) and MARSNAV_DART_LIBRARY is not set", message)
    assert all(p in message for p in resources.DART_DEBIAN_PACKAGES) and "`make dart`" in message


def test_the_dart_library_is_the_environment_s_then_the_package_s_then_the_checkout_s(tmp_path, monkeypatch):
    env, packaged, checkout = (tmp_path / name / resources.DART_LIBRARY_NAME for name in ("env", "pkg", "build"))
    monkeypatch.setattr(resources, "packaged_dart_library", lambda: packaged)
    monkeypatch.setattr(resources, "checkout_dart_library", lambda: checkout)
    monkeypatch.delenv(resources.DART_LIBRARY_ENV, raising=False)
    with pytest.raises(resources.MissingData, match=r"build/libmarsnav_dart\.so is not built \(run `make dart`"):
        resources.dart_library()
    for path in (checkout, packaged, env):  # each one found takes over from the one before
        path.parent.mkdir()
        path.write_bytes(b"")
        if path == env:
            monkeypatch.setenv(resources.DART_LIBRARY_ENV, str(env))
        assert resources.dart_library() == path


def test_the_package_s_library_is_in_the_package_and_a_checkout_has_none():
    """The wheel's copy is marsnav/_native/ (where the CMake project installs it); in this
    editable install there is none, and the library is the checkout's build (or missing)."""
    assert resources.packaged_dart_library() == PACKAGE / "_native" / resources.DART_LIBRARY_NAME
    assert not resources.packaged_dart_library().exists()
    cmake = (REPO / "native" / "dart_plant" / "CMakeLists.txt").read_text(encoding="utf-8")
    assert re.search(r"^install\(TARGETS marsnav_dart LIBRARY DESTINATION marsnav/_native COMPONENT marsnav_dart\)$",
                     cmake, re.M)
    assert resources.checkout_dart_library() == REPO / "native" / "dart_plant" / "build" / resources.DART_LIBRARY_NAME


def _build_settings() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def test_the_build_compiles_the_dart_plant_into_the_wheel_and_not_into_the_editable_install():
    pyproject = _build_settings()
    assert pyproject["build-system"]["build-backend"] == "scikit_build_core.build"
    skbuild = pyproject["tool"]["scikit-build"]
    assert skbuild["cmake"]["source-dir"] == "native/dart_plant"
    assert skbuild["install"]["components"] == ["marsnav_dart"] and skbuild["wheel"]["packages"] == ["marsnav"]
    assert skbuild["wheel"]["py-api"] == "py3"  # a C ABI loaded with ctypes: any Python 3 on the platform
    # the editable install: a .pth to the checkout (importlib.resources gives its folders), no CMake
    assert skbuild["editable"]["mode"] == "inplace"
    assert {"if": {"state": "editable"}, "wheel": {"cmake": False}} in skbuild["overrides"]
    # the sdist holds the CMake project the wheel is built from
    for source in ("CMakeLists.txt", "src/marsnav_dart.cpp", "include/marsnav_dart.h"):
        assert any(fnmatch.fnmatch(f"/native/dart_plant/{source}", p) for p in skbuild["sdist"]["include"]), source


def _configure(tmp_path: Path, *defines: str, pkg_config_libdir: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if pkg_config_libdir is not None:  # pkg-config then finds no package: a machine without them
        env["PKG_CONFIG_LIBDIR"] = str(pkg_config_libdir)
        env.pop("PKG_CONFIG_PATH", None)
    return subprocess.run(["cmake", "-S", str(REPO / "native" / "dart_plant"), "-B", str(tmp_path / "build"),
                           *defines], env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed (scripts/debian-packages.txt)")
def test_without_ign_physics_the_native_build_succeeds_and_builds_nothing_saying_why(tmp_path):
    empty = tmp_path / "no-pkg-config"
    empty.mkdir()
    done = _configure(tmp_path, pkg_config_libdir=empty)
    assert done.returncode == 0, done.stdout + done.stderr
    said = " ".join(done.stderr.split())
    assert "libmarsnav_dart (the DART physics back end, `--physics dart`) is not built" in said
    assert "not found: ignition-physics5, ignition-physics5-dartsim, ignition-plugin1-loader, sdformat12, ode" in said
    assert all(p in said for p in resources.DART_DEBIAN_PACKAGES)
    built = subprocess.run(["cmake", "--build", str(tmp_path / "build")], capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    assert not list((tmp_path / "build").rglob(resources.DART_LIBRARY_NAME))
    # MARSNAV_DART=ON (what `make dart` passes): missing packages are an error; OFF skips quietly
    required = _configure(tmp_path / "on", "-DMARSNAV_DART=ON", pkg_config_libdir=empty)
    assert required.returncode != 0 and "libmarsnav_dart needs ign-physics5, sdformat12 and ODE" in required.stderr
    skipped = _configure(tmp_path / "off", "-DMARSNAV_DART=OFF")
    assert skipped.returncode == 0 and "libmarsnav_dart is not built (MARSNAV_DART=OFF)" in skipped.stdout


def _declared_patterns() -> list[str]:
    """The files of marsnav/_data the sdist (and so the wheel) holds, relative to marsnav/_data."""
    prefix = "/marsnav/_data/"
    return [p.removeprefix(prefix) for p in _build_settings()["tool"]["scikit-build"]["sdist"]["include"]
            if p.startswith(prefix)]


def test_the_package_data_covers_every_shipped_file():
    patterns = _declared_patterns()
    data = resources.data_dir()
    handed_out = [*resources.shipped_policies(), *(p.with_suffix(".json") for p in resources.shipped_policies()),
                  *(p.with_suffix(".zip") for p in resources.shipped_policies()),
                  resources.shipped_world("harmonic"), resources.shipped_world("fortress"),
                  resources.shipped_config("assignment"), resources.ros_parameters_file()]
    ros = resources.ros_package_source()
    handed_out += [p for p in ros.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    for path in handed_out:
        relative = path.relative_to(REPO).as_posix()  # the links in marsnav/_data mirror the checkout
        assert (data / relative).exists()
        assert any(fnmatch.fnmatch(relative, pattern) for pattern in patterns), f"{relative} is not package data"


def test_one_version_which_the_command_prints():
    pyproject = _build_settings()
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert {"provider": "scikit_build_core.metadata.regex", "field": "version",
            "input": "marsnav/__init__.py"} in pyproject["tool"]["dynamic-metadata"]
    # what the regex provider reads: the one assignment in marsnav/__init__.py
    assert re.findall(r'^__version__ = "(.+)"$', (PACKAGE / "__init__.py").read_text(encoding="utf-8"),
                      re.M) == [marsnav.__version__]
    printed = subprocess.run([str(Path(sys.executable).parent / "marsnav"), "--version"], capture_output=True,
                             text=True, cwd="/")
    assert printed.stdout.strip() == f"marsnav {marsnav.__version__}", printed.stderr
    package_xml = (resources.ros_package_source() / "package.xml").read_text(encoding="utf-8")
    assert f"<version>{marsnav.__version__}</version>" in package_xml


def test_requires_python_and_the_classifiers_name_the_tested_python():
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    tested = f"{sys.version_info.major}.{sys.version_info.minor}"
    versions = [c.rpartition(" :: ")[2] for c in project["classifiers"]
                if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)]
    assert versions == [tested] and project["requires-python"] == f">={tested}"
    assert project["license"] == "MIT" and (REPO / "LICENSE").is_file() and project["license-files"] == ["LICENSE"]


def test_verify_without_its_shipped_policies_is_an_error_not_a_baseline_campaign(tmp_path, capsys):
    from marsnav.cli import main

    code = main(["verify", "--models-dir", str(tmp_path), "--episodes", "10", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1 and not (tmp_path / "out" / "summary.json").exists()
    assert "lacks the shipped policies ppo_nofilter.npz, ppo_cbf.npz, ppo_cbf_f1.npz" in err and "--policies" in err
    # the default is the package's models: every shipped policy is a default row
    from marsnav.verification.cli import DEFAULT_POLICIES

    assert {p.stem for p in resources.shipped_policies()} <= set(DEFAULT_POLICIES)


def test_report_defaults_are_the_checkouts_and_outside_one_it_asks_for_them(tmp_path, monkeypatch, capsys):
    from marsnav.cli import main
    from marsnav.report import cli as report_cli

    assert report_cli._in_checkout("results") == REPO / "results"
    monkeypatch.setattr(resources, "source_checkout", lambda: None)  # an installed wheel
    assert main(["report"]) == 2
    assert "--out is required: its default is docs/REPORT.md of a marsnav checkout" in capsys.readouterr().err
    assert main(["report", "--out", str(tmp_path / "R.md")]) == 2
    assert "--results is required" in capsys.readouterr().err
