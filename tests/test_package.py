"""A package, not a checkout: every default reads shipped data through marsnav.resources.

* no module of ``marsnav`` finds anything through its own location (``__file__``, ``parents[``):
  data is package data, found with importlib.resources (``marsnav/resources.py``);
* every accessor of ``marsnav.resources`` finds what ships (both worlds, every policy with its
  metadata, the configurations, the ROS package and its parameters file) and, when it is not
  there, raises ``MissingData`` naming it;
* the package data declared in ``pyproject.toml`` covers every file the accessors hand out, and
  the one version is the one ``marsnav --version`` prints.

The wheel itself, installed elsewhere and run from another directory, is tests/test_distribution.py
(slow).
"""

from __future__ import annotations

import fnmatch
import re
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
    with pytest.raises(resources.MissingData, match=r"not part of the installed package and "
                                                    r"MARSNAV_DART_LIBRARY is not set .*make dart"):
        resources.dart_library()


def _declared_patterns() -> list[str]:
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    return pyproject["tool"]["setuptools"]["package-data"]["marsnav._data"]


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
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "marsnav.__version__"}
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
