"""Hostile inputs and faults outside the ROS graph: one clear line, nothing lost, no survivors.

Every probe runs the real command (in-process through ``marsnav.cli.main``, or as a process when
signals and children are the point) and checks what a user sees: the exit code, the one line on
stderr, the files written and the processes left behind.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import PREFER_PYTHONPATH

import marsnav
from marsnav import cli
from marsnav.cli import main
from marsnav.compose import build_filter
from marsnav.env.rover_env import MarsRoverEnv
from marsnav.env.scenario import Scenario
from marsnav.safety.cbf_filter import MAX_NOMINAL_SPEED_FACTOR, SOLVERS
from marsnav.sdf.world import write_world
from marsnav.system import SystemConfig
from marsnav.verification import store
from marsnav.verification.campaign import campaign_shards
from marsnav.verification.cli import build_spec
from marsnav.verification.spec import CampaignSpec, Shard

ROOT = Path(__file__).resolve().parents[1]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    """``marsnav ARGV`` in-process: exit code, stdout, the non-empty stderr lines."""
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


# -- 5. one error path ---------------------------------------------------------------------------
def test_marsnav_alone_prints_the_help_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys)
    assert code == 2 and out == ""
    assert err[0].startswith("usage: marsnav") and any("evaluate" in line for line in err)


@pytest.mark.parametrize("argv, names", [
    (["evaluate", "--policy", "p.npz", "--seed", "-1"], "argument --seed: must be at least 0, got -1"),
    (["evaluate", "--policy", "p.npz", "--episodes", "0"], "argument --episodes: must be at least 1"),
    (["verify", "--seed", "-1"], "argument --seed"),
    (["verify", "--episodes", "0"], "argument --episodes"),
    (["verify", "--workers", "0"], "argument --workers"),
    (["verify", "--oracle-radius", "nan"], "argument --oracle-radius"),
    (["deploy", "--out", "o", "--timeout", "-1"], "argument --timeout"),
    (["world", "--out", "w.sdf", "--seed", "-3"], "argument --seed"),
    (["sim", "--policy", "straight", "--out", "o", "--size", "10x10"], "argument --size: 10x10 is outside"),
    (["sim", "--policy", "straight", "--out", "o", "--size", "big"], "argument --size: must look like"),
    (["sim", "--policy", "straight", "--out", "o", "--fps", "0"], "argument --fps"),
    (["export", "m.zip", "--check-samples", "-5"], "argument --check-samples"),
    (["train", "--seed", "-1"], "argument --seed"),
    (["evaluate", "--policy", "p.npz", "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
    (["evaluate"], "the following arguments are required: --policy"),
    (["nonsense"], "invalid choice: 'nonsense'"),
])
def test_bad_flag_values_are_one_line_usage_errors(argv: list[str], names: str, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # nothing may be written anywhere, least of all in the repository
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err) == 1 and names in err[0], err
    assert err[0].startswith("marsnav")
    assert list(tmp_path.iterdir()) == []


def test_values_that_do_not_fit_together_are_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "verify", "--policies", "straight_line", "--shard-size", "7",
                       "--out", str(tmp_path / "c"))
    assert code == 2 and len(err) == 1 and "shard size for F0" in err[0]
    code, _, err = run(capsys, "train", "--n-envs", "3", "--n-steps", "5", "--batch-size", "0",
                       "--runs-dir", str(tmp_path / "runs"))
    assert code == 2 and len(err) == 1 and err[0].startswith("marsnav train: error: training settings:")
    assert not (tmp_path / "runs").exists()


def test_a_configuration_error_exits_2_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("filter:\n  gamma: 3\n")
    code, _, err = run(capsys, "world", "--config", str(bad), "--out", str(tmp_path / "w.sdf"))
    assert code == 2 and len(err) == 1
    assert err[0].startswith("marsnav world: configuration error: filter.gamma")
    assert not (tmp_path / "w.sdf").exists()


def test_out_paths_that_cannot_be_used_are_refused_before_any_work(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "a_folder"
    folder.mkdir()
    code, _, err = run(capsys, "world", "--out", str(folder))
    assert code == 2 and err == [f"marsnav world: error: --out {folder} is a folder; give a file name"]
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    code, _, err = run(capsys, "verify", "--policies", "straight_line", "--episodes", "10", "--out", str(a_file))
    assert code == 2 and len(err) == 1 and f"--out {a_file} is a file" in err[0]
    code, _, err = run(capsys, "sim", "--policy", "straight", "--out", str(a_file))
    assert code == 2 and len(err) == 1 and f"--out {a_file} is a file" in err[0]
    code, _, err = run(capsys, "evaluate", "--policy", "p.npz", "--out", str(folder))
    assert code == 2 and len(err) == 1 and "is a folder" in err[0]
    assert a_file.read_text() == "keep me" and list(folder.iterdir()) == []


@pytest.fixture
def read_only_folder(tmp_path: Path):
    """A folder nobody can write to: mode 0555, and for root (whom mode bits do not stop) a
    read-only tmpfs mounted on it; the command checks by trying to write, so both count."""
    folder = tmp_path / "locked"
    folder.mkdir()
    mounted = False
    if os.geteuid() == 0:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"running as root and cannot mount a read-only tmpfs: {done.stderr.strip()}")
        mounted = True
    else:
        folder.chmod(0o555)
    try:
        yield folder
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], check=True)
        else:
            folder.chmod(0o755)


def test_verify_refuses_a_read_only_out_folder_before_any_work(read_only_folder: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "verify", "--policies", "straight_line", "--episodes", "10",
                       "--no-progress", "--out", str(read_only_folder))
    assert code == 2
    assert len(err) == 1 and f"--out {read_only_folder} cannot be written" in err[0], err
    assert list(read_only_folder.iterdir()) == []


def test_deploy_refuses_a_read_only_out_folder_before_any_work(read_only_folder: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """``marsnav deploy`` names ``--out`` too (exit 2) before it builds or starts anything (the
    over-long and not-a-folder cases: tests/test_deploy_faults.py)."""
    code, _, err = run(capsys, "deploy", "--policy", "straight_line", "--out", str(read_only_folder / "run"))
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"marsnav deploy: error: --out {read_only_folder / 'run'} cannot be"), err
    assert list(read_only_folder.iterdir()) == []


def test_an_unexpected_exception_is_one_line_with_its_type(capsys: pytest.CaptureFixture[str],
                                                          monkeypatch) -> None:
    """The error path itself, through a throw-away subcommand whose run fails with a bug."""
    module = types.ModuleType("marsnav_test_explode")
    module.add_arguments = lambda parser: None

    def broken(args):  # noqa: ANN001, ANN202
        return {}["missing"]

    module.run = broken
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setitem(cli.COMMANDS, "explode", (module.__name__, "fails"))
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    code, _, err = run(capsys, "explode")
    assert code == 1
    assert err == ["marsnav explode: unexpected KeyError: 'missing' (rerun with MARSNAV_DEBUG=1 for "
                   "the traceback, and please report it)"]
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    with pytest.raises(KeyError):
        main(["explode"])


# -- 5. the slim install: a missing optional dependency is one line naming its extra ----------
def marsnav_without(blocked: tuple[str, ...], argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``marsnav ARGV`` in a fresh interpreter of this venv in which importing each module of
    ``blocked`` fails as it does where it is not installed (``sys.modules[name] = None`` makes
    ``import name`` raise ModuleNotFoundError); everything else, marsnav included, is real."""
    program = (f"import sys\nfor name in {list(blocked)!r}:\n    sys.modules[name] = None\n"
               f"from marsnav.cli import main\nsys.exit(main({argv!r}))\n")
    env = {**os.environ, cli.DEBUG_ENV: "0"}
    return subprocess.run([sys.executable, "-c", program], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("blocked, argv, module, extra", [
    ("scipy", ["verify", "--policies", "straight_line", "--episodes", "10", "--no-progress"], "scipy", "verify"),
    ("mujoco", ["sim", "--policy", "straight", "--no-video"], "mujoco", "sim"),
    ("torch", ["train", "--total-timesteps", "64"], "torch", "train"),
])
def test_a_missing_optional_dependency_names_the_extra_to_install(blocked: str, argv: list[str], module: str,
                                                                  extra: str, tmp_path: Path) -> None:
    out = ["--runs-dir", str(tmp_path / "runs")] if argv[0] == "train" else ["--out", str(tmp_path / "out")]
    done = marsnav_without((blocked,), [*argv, *out], tmp_path)
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.splitlines() == [f"marsnav {argv[0]}: needs {module}, which the slim install leaves "
                                        f"out; install it with pip install 'marsnav[{extra}]'"]
    runs = tmp_path / "runs"  # train checks it can write there, then stops before any run
    assert not runs.exists() or list(runs.iterdir()) == []


def test_a_missing_module_of_no_extra_stays_an_unexpected_error(tmp_path: Path) -> None:
    """Control: only the modules of an extra get the install hint; a part of marsnav that will
    not import is a bug, reported as one."""
    done = marsnav_without(("marsnav.verification.oracle",),
                           ["verify", "--policies", "straight_line", "--out", str(tmp_path / "out")], tmp_path)
    assert done.returncode == 1
    (line,) = done.stderr.splitlines()
    assert line.startswith("marsnav verify: unexpected ModuleNotFoundError: ") and "marsnav.verification.oracle" in line
    assert "pip install" not in line


def _requirement_name(requirement: str) -> str:
    name = requirement.split(";")[0].split("[")[0]
    for sign in "<>=!~ ":
        name = name.split(sign)[0]
    return re.sub(r"[-_.]+", "-", name).lower()


def test_the_optional_modules_are_exactly_the_extras_of_pyproject() -> None:
    """cli.OPTIONAL_MODULES against pyproject.toml: every module is a requirement of its extra
    (by the distribution installed here that provides it), and every requirement of an extra
    (but marsnav's own extras) has its module in the table."""
    from importlib.metadata import packages_distributions

    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    provides = packages_distributions()
    for extra, modules in cli.OPTIONAL_MODULES.items():
        wanted = {_requirement_name(r) for r in extras[extra] if not r.startswith("marsnav[")}
        found = {_requirement_name(d) for module in modules for d in provides.get(module, [])}
        for module in modules:
            assert {_requirement_name(d) for d in provides.get(module, [])} & wanted, (extra, module)
        assert wanted <= found, (extra, sorted(wanted - found))


# -- 5. runs that end badly exit 1, with their summary ------------------------------------------
HIT = Scenario([3.0, 12.5], [22.0, 12.5], [[7.5, 12.5], [12.5, 3.0]])
"""The straight line from the start to the target runs into boulder 0 after ~2 m."""


def _sim_ends_badly(tmp_path: Path, capsys: pytest.CaptureFixture[str], event: str, *extra: str) -> None:
    pytest.importorskip("mujoco")
    world = write_world(tmp_path / "hit.sdf", HIT)
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "sim", "--world", str(world), "--policy", "straight", "--out", str(out),
                            "--no-video", *extra)
    summary = json.loads((out / "summary.json").read_text())
    assert code == 1 and summary["event"] == event
    assert json.loads(stdout)["event"] == event
    # An unfiltered run says so first (issue 22).
    warning = (["marsnav sim: warning: running WITHOUT the safety filter (--filter none): nothing keeps the "
                "rover clear of the boulders or on the map"] if "none" in extra else [])
    # A run with a contact fails, and its last line says so (issue 22).
    first = summary["contact_events"][0] if summary["contacts"] else None
    touched = "" if first is None else (
        f"; the rover touched {first['boulder']} ({summary['contacts']} contact"
        f"{'s' if summary['contacts'] != 1 else ''}, the first at {first['time_s']:.2f} s by its "
        f"{first['link']}): a run with a contact fails")
    assert err == [*warning, f"marsnav sim: the episode ended in {event} after {summary['cycles']} cycles"
                   f"{touched} (wrote {out}/summary.json)"]
    assert (out / "rover_log.txt").stat().st_size > 0 and (out / "trajectory.png").is_file()


def test_sim_exits_1_on_a_timeout_and_still_writes_its_summary(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    short = tmp_path / "short.yaml"
    short.write_text("env:\n  max_steps: 3\n")
    _sim_ends_badly(tmp_path, capsys, "timeout", "--config", str(short))


@pytest.mark.slow
def test_sim_exits_1_on_a_collision_and_still_writes_its_summary(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    _sim_ends_badly(tmp_path, capsys, "collision", "--filter", "none")


def test_evaluate_exits_1_exactly_when_an_episode_collides_or_leaves_the_map(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    policy = ROOT / "models" / "ppo_cbf_f1.npz"
    if not policy.is_file():
        pytest.skip("needs models/ppo_cbf_f1.npz")
    outcomes = {}
    for mode in ("on", "off"):
        out = tmp_path / f"{mode}.json"
        code, _, err = run(capsys, "evaluate", "--policy", str(policy), "--episodes", "300", "--seed", "777",
                           "--filter", mode, "--fidelity", "F1", "--out", str(out))
        counts = json.loads(out.read_text())["counts"]
        unsafe = counts["collision"] + counts["out_of_bounds"]
        assert code == (1 if unsafe else 0) and sum(counts.values()) == 300
        if mode == "off":  # an unfiltered run says so first (issue 22)
            assert err[0] == ("marsnav evaluate: warning: running WITHOUT the safety filter (--filter off): "
                              "nothing keeps the rover clear of the boulders or on the map"), err
            err = err[1:]
        if unsafe:
            assert len(err) == 1 and err[0].startswith("marsnav evaluate: ") and "in 300 episodes" in err[0]
        else:
            assert err == []
        outcomes[mode] = unsafe
    assert outcomes["on"] == 0  # the filter: exit 0
    assert outcomes["off"] > 0  # the same policy without it collides here: exit 1, summary written


# -- 6. the world must match the configuration before anything drives --------------------------
def _radius_world(path: Path) -> Path:
    wide = SystemConfig().replace(**{"env.boulder_radius_m": 2.2, "env.min_boulder_separation_m": 12.0})
    return write_world(path, Scenario([3.0, 12.5], [22.0, 12.5], [[12.5, 12.5], [12.5, 3.0]]), config=wide)


UNSAFE = {
    "boulder_on_start": (Scenario([5.0, 5.0], [20.0, 20.0], [[6.0, 5.0], [12.0, 20.0]]), "rover start"),
    "target_in_boulder": (Scenario([5.0, 5.0], [20.0, 20.0], [[20.5, 20.0], [12.0, 5.0]]), "target lies"),
    "overlapping_disks": (Scenario([3.0, 3.0], [22.0, 22.0], [[12.0, 12.0], [15.0, 12.0]]), "overlap"),
}


@pytest.mark.parametrize("case", ["boulder_radius", *UNSAFE])
def test_sim_refuses_a_world_that_does_not_match_the_configuration(case: str, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    if case == "boulder_radius":
        world, words = _radius_world(tmp_path / "w.sdf"), "has radius 2.2 m, but the safety filter guards"
    else:
        scenario, words = UNSAFE[case]
        world = write_world(tmp_path / "w.sdf", scenario)
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "sim", "--world", str(world), "--policy", "straight", "--out", str(out))
    assert code == 2 and stdout == ""
    assert len(err) == 1 and err[0].startswith(f"marsnav sim: error: {world}: ") and words in err[0], err
    assert list(out.iterdir()) == []  # nothing driven, nothing written


@pytest.mark.parametrize("case", list(UNSAFE))
def test_world_refuses_an_unsafe_scenario_unless_allowed(case: str, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    scenario, words = UNSAFE[case]
    out = tmp_path / "w.sdf"
    text = json.dumps(scenario.to_dict())
    code, stdout, err = run(capsys, "world", "--scenario", text, "--out", str(out))
    assert code == 2 and stdout == "" and len(err) == 1
    assert words in err[0] and "--allow-unsafe" in err[0]
    assert not out.exists()
    code, stdout, err = run(capsys, "world", "--scenario", text, "--out", str(out), "--allow-unsafe")
    assert code == 0 and json.loads(stdout)["world"] == str(out) and out.is_file()
    assert err and all(line.startswith("marsnav world: warning: ") for line in err)
    assert words in err[0]


# -- 6. the env and the filter at their boundaries ----------------------------------------------
@pytest.mark.parametrize("options, error, words", [
    ([1, 2], TypeError, "reset(options=...) must be a dict"),
    ("scenario", TypeError, "got str"),
    ({"scenraio": None}, ValueError, "unknown key(s) ['scenraio']"),
    ({"scenario": [1, 2]}, TypeError, "options['scenario'] must be a marsnav.env.Scenario"),
])
def test_env_reset_refuses_bad_options_by_name(options, error, words) -> None:  # noqa: ANN001
    env = MarsRoverEnv()
    with pytest.raises(error) as caught:
        env.reset(seed=0, options=options)
    assert words in str(caught.value)
    assert env.reset(seed=0, options={})[0].shape == (7,)


HUGE = st.floats(min_value=MAX_NOMINAL_SPEED_FACTOR * 0.5 * 1.0001, max_value=1.7976931348623157e308,
                 allow_nan=False, allow_infinity=False)


@settings(max_examples=200)
@given(speed=HUGE, angle=st.floats(-math.pi, math.pi), x=st.floats(3.0, 22.0), y=st.floats(3.0, 22.0))
def test_a_huge_finite_nominal_gives_a_finite_safe_velocity_of_at_most_v(speed, angle, x, y) -> None:
    config = SystemConfig()
    flt = build_filter(config)
    v = config.env.speed_m_s
    boulders = np.array([[x + 3.0, y], [x, y - 3.5]])
    position = np.array([x, y])
    w_nom = np.array([speed * math.cos(angle), speed * math.sin(angle)])
    if not np.all(np.isfinite(w_nom)):
        return
    h = flt.barriers(position, boulders)
    for w in (flt.filter(position, boulders, w_nom), flt.solve(position, boulders, w_nom).velocity):
        assert np.all(np.isfinite(w)) and np.hypot(*w) <= v * (1 + 1e-12)
        # the discrete CBF condition on the true barriers after the step (as the filter's own
        # properties check it, to the solver's accuracy)
        assert np.all(flt.barriers(position + w * flt.dt_s, boulders) >= (1 - flt.gamma) * h - 1e-8)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_bounds_the_largest_float_nominal(solver: str) -> None:
    if solver != "exact":
        pytest.importorskip(solver)
    config = SystemConfig().replace(**{"filter.solver": solver})
    flt = build_filter(config)
    position, boulders = np.array([12.5, 12.5]), np.array([[20.0, 20.0], [5.0, 12.0]])
    for w_nom in ([1e308, 1e308], [-1.7976931348623157e308, 0.0], [3e200, -1e200]):
        w = flt.filter(position, boulders, np.array(w_nom))
        assert np.all(np.isfinite(w)) and np.hypot(*w) <= config.env.speed_m_s * (1 + 1e-12)
        # The direction is kept when it is safe.
        assert np.dot(w, w_nom) > 0


# -- 3. verify --resume trusts no stored file blindly -------------------------------------------
VERIFY = ["verify", "--policies", "straight_line", "--fidelity", "F0", "--filter", "off", "on",
          "--episodes", "60", "--shard-size", "20", "--workers", "1", "--no-progress", "--no-plots"]


def verify(capsys: pytest.CaptureFixture[str], out: Path, *extra: str) -> tuple[int, list[str]]:
    code, _, err = run(capsys, *VERIFY, "--out", str(out), *extra)
    return code, err


def results(out: Path) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    return {k: v for k, v in summary.items() if k != "run"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[int, Path]:
    """Uninterrupted campaigns with seeds 0 and 1 (the yardsticks every probe must reproduce)."""
    runs = {}
    for seed in (0, 1):
        out = tmp_path_factory.mktemp(f"reference{seed}")
        assert main([*VERIFY, "--seed", str(seed), "--out", str(out)]) == 0
        runs[seed] = out
    return runs


def campaign_of(argv: list[str]) -> tuple[CampaignSpec, list[Shard]]:
    """The campaign ``marsnav ARGV`` (a ``verify`` command line) runs, and its shards."""
    spec = build_spec(cli.command_parser("verify")[0].parse_args(argv[1:]))
    return spec, campaign_shards(spec)


def _shard(out: Path, seed: int, name: str) -> tuple[Path, Shard, CampaignSpec]:
    """The stored file, the Shard and the spec of the campaign in ``out`` whose shard key starts
    with ``name``."""
    spec, shards = campaign_of([*VERIFY, "--seed", str(seed), "--out", str(out)])
    (shard,) = [s for s in shards if s.key.startswith(name)]
    return store.shard_path(out, shard), shard, spec


def test_a_shard_copied_from_another_seed_is_redone_with_a_warning(reference, tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "seed1"
    shutil.copytree(reference[1], out)
    path, _, _ = _shard(out, 1, "F0-straight_line-off__000000020")
    shutil.copyfile(reference[0] / path.relative_to(out), path)  # seed 0's file under the same name
    code, err = verify(capsys, out, "--seed", "1", "--resume")
    assert code == 0
    assert err == [f"marsnav verify: warning: shard {path} belongs to another campaign (its key differs "
                   f"in seed); it is redone (the file is kept as {path.parent / 'rejected' / path.stem}.1.npz)"]
    assert results(out) == results(reference[1])
    assert json.loads((out / "summary.json").read_text())["run"]["shards_run"] == 1


def test_a_shard_computed_by_other_code_is_redone_with_a_warning(reference, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """A stored shard whose key records other sources (as one written before a code change does)."""
    out = tmp_path / "c"
    shutil.copytree(reference[0], out)
    path, shard, spec = _shard(out, 0, "F0-straight_line-off__000000020")
    with np.load(path, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    key = json.loads(str(arrays[store.KEY_ARRAY]))
    assert key["code"] == {"marsnav_version": marsnav.__version__,
                           "sources_sha256": store.source_sha256(store.ROLLOUT_SOURCES)}
    key["code"]["sources_sha256"] = "0" * 64
    arrays[store.KEY_ARRAY] = np.array(json.dumps(key))
    np.savez(path, **arrays)
    code, err = verify(capsys, out, "--seed", "0", "--resume")
    assert code == 0
    assert err == [f"marsnav verify: warning: shard {path} was computed by another version of marsnav (its "
                   f"key differs in code.sources_sha256); it is redone (the file is kept as "
                   f"{path.parent / 'rejected' / path.stem}.1.npz)"]
    assert results(out) == results(reference[0])
    assert json.loads((out / "summary.json").read_text())["run"]["shards_run"] == 1


def test_a_code_change_redoes_exactly_the_shards_it_shapes(reference, tmp_path: Path) -> None:
    """The real thing: a campaign run by a copy of the package, the copy's filter code edited
    (a comment: the numbers stay), then ``--resume``: every row shard is redone with one warning
    each, the oracle's shards (whose sources did not change) are kept."""
    installed = tmp_path / "site"
    shutil.copytree(ROOT / "marsnav", installed / "marsnav", ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "campaign"
    argv = [*VERIFY, "--seed", "0", "--out", str(out)]

    def marsnav_of_the_copy(*extra: str) -> subprocess.CompletedProcess:
        program = (PREFER_PYTHONPATH + "import marsnav\nprint(marsnav.__file__)\nfrom marsnav.cli import main\n"
                   f"sys.exit(main({[*argv, *extra]!r}))\n")
        return subprocess.run([sys.executable, "-c", program], cwd=tmp_path, capture_output=True, text=True,
                              env={**os.environ, "PYTHONPATH": str(installed)}, timeout=600)

    first = marsnav_of_the_copy()
    assert first.returncode == 0 and first.stderr == "", first.stderr
    assert Path(first.stdout.splitlines()[0]) == installed / "marsnav" / "__init__.py"
    with open(installed / "marsnav" / "safety" / "barriers.py", "a", encoding="utf-8") as handle:
        handle.write("\n# an edit after the first run\n")
    second = marsnav_of_the_copy("--resume")
    assert second.returncode == 0, second.stderr
    _, shards = campaign_of(argv)
    rows = [s for s in shards if s.row is not None]
    assert len(rows) == 6 and len(shards) > len(rows)  # two rows of three shards, and the oracle's
    assert sorted(second.stderr.splitlines()) == sorted(
        f"marsnav verify: warning: shard {store.shard_path(out, s)} was computed by another version of "
        f"marsnav (its key differs in code.sources_sha256); it is redone (the file is kept as "
        f"{out / 'shards' / 'rejected' / store.shard_path(out, s).stem}.1.npz)" for s in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["shards_run"] == len(rows)
    assert results(out) == results(reference[0])  # the same numbers: the edit was a comment


def _broken(case: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    arrays = dict(arrays)
    if case == "missing_array":
        del arrays["steps"]
    elif case == "wrong_length":
        arrays = {k: (v[:-1] if not k.startswith("worst_") else v) for k, v in arrays.items()}
    elif case == "unknown_event":
        arrays["event"] = arrays["event"].copy()
        arrays["event"][3] = 99
    elif case == "nan_time":
        arrays["time_s"] = np.where(np.arange(len(arrays["time_s"])) == 0, np.nan, arrays["time_s"])
    elif case == "worst_outside":
        arrays["worst_index"] = arrays["worst_index"] + 1000
    return arrays


@pytest.mark.parametrize("case, words", [
    ("empty", "cannot be read"),
    ("garbage", "cannot be read"),
    ("no_key", "records no campaign key"),
    ("missing_array", "lacks the arrays ['steps']"),
    ("wrong_length", "expected 20 numbers"),
    ("unknown_event", "unknown event codes [99]"),
    ("nan_time", "holds NaN"),
    ("worst_outside", "worst_index"),
])
def test_a_malformed_shard_is_redone_with_a_warning(case: str, words: str, reference, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    shutil.copytree(reference[0], out)
    path, shard, spec = _shard(out, 0, "F0-straight_line-off__000000020")
    if case == "empty":
        path.write_bytes(b"")
    elif case == "garbage":
        path.write_bytes(b"PK\x03\x04" + os.urandom(64))
    else:
        arrays = store.load_shard(out, shard, spec)
        store.write_shard(out, shard, _broken(case, arrays), None if case == "no_key" else spec)
    code, err = verify(capsys, out, "--seed", "0", "--resume")
    assert code == 0
    assert len(err) == 1 and err[0].startswith(f"marsnav verify: warning: shard {path} ") and words in err[0], err
    assert "it is redone" in err[0]
    assert results(out) == results(reference[0])
    assert len(list((out / "shards" / "rejected").glob("*.npz"))) == 1


def test_unreadable_run_log_lines_are_skipped_with_a_warning(reference, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    shutil.copytree(reference[0], out)
    runs = out / "runs.jsonl"
    before = runs.read_bytes()
    runs.write_bytes(before + b'{"wall_time_s": "soon"}\n\xff\xfe garbage\n{"wall_time_s": 1.0, "cpu_ti')
    code, err = verify(capsys, out, "--seed", "0", "--resume")
    assert code == 0
    assert err == [f"marsnav verify: warning: {runs}:{n} is not a run record; skipped (the shards, not "
                   "this log, hold the results)" for n in (2, 3, 4)]
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["run"]["invocations"]) == 2  # the first run and this one; the new line is whole
    assert results(out) == results(reference[0])
    assert runs.read_bytes().startswith(before)  # nothing of the log was lost


def test_every_summary_count_adds_up_to_its_episodes(reference) -> None:
    summary = json.loads((reference[0] / "summary.json").read_text())
    for row in [*summary["rows"], summary["oracle"]]:
        assert sum(row["counts"].values()) == row["episodes"] == 60


# -- 4. clean shutdown of verify -----------------------------------------------------------------
SHUTDOWN = ["verify", "--policies", "straight_line", "--fidelity", "F2", "--filter", "on",
            "--episodes", "8", "--shard-size", "4", "--seed", "5", "--workers", "2", "--no-progress",
            "--no-plots"]
"""Two oracle shards (seconds), then two F2 shards (MuJoCo, tens of seconds each): interrupted
while both workers are inside an F2 shard, a driver that waited for them, or workers that
outlived their driver, would show."""
PROMPT_EXIT_S = 10.0
"""From the signal to the driver's exit (an F2 shard here takes three times as long)."""


def session_processes(sid: int) -> list[str]:
    """Live (not zombie) processes of session ``sid``, as ``pid comm``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        comm = stat[stat.index("(") + 1: stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[3]) == sid and fields[0] != "Z":
            found.append(f"{entry.name} {comm}")
    return found


def no_survivors(sid: int, within_s: float = PROMPT_EXIT_S) -> list[str]:
    deadline = time.monotonic() + within_s
    while (left := session_processes(sid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def start_verify(out: Path) -> subprocess.Popen:
    """``marsnav verify`` as its own session (so that every descendant can be found), once the
    oracle shards are stored and both workers are inside an F2 shard."""
    process = subprocess.Popen([sys.executable, "-m", "marsnav.cli", *SHUTDOWN, "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list((out / "shards").glob("oracle*.npz"))) < 2:
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    time.sleep(1.0)  # both workers take up an F2 shard
    assert not list((out / "shards").glob("F2*.npz"))
    children = [p for p in session_processes(process.pid) if not p.startswith(f"{process.pid} ")]
    assert len(children) >= 3, children  # two workers and the resource tracker
    return process


def interrupt_and_check(tmp_path: Path, how: str) -> Path:
    out = tmp_path / "interrupted"
    process = start_verify(out)
    signalled = time.monotonic()
    if how == "SIGINT":  # a terminal's Ctrl-C: the whole foreground process group
        os.killpg(process.pid, signal.SIGINT)
    else:
        os.kill(process.pid, getattr(signal, how))
    _, stderr = process.communicate(timeout=120)
    exited_s = time.monotonic() - signalled
    assert no_survivors(process.pid) == []
    oracles = sorted(s.key for s in campaign_of([*SHUTDOWN, "--out", str(out)])[1] if s.row is None)
    assert sorted(p.stem for p in (out / "shards").glob("*.npz")) == oracles and len(oracles) == 2
    if how == "SIGKILL":  # nothing of the driver ran; the kernel ended its workers (PR_SET_PDEATHSIG)
        assert process.returncode == -signal.SIGKILL
        return out
    assert exited_s < PROMPT_EXIT_S, exited_s  # did not wait for the running F2 shards
    assert process.returncode == 128 + getattr(signal, how)
    assert stderr.strip().splitlines() == [
        f"marsnav verify: interrupted by {how}; every worker has stopped; the finished shards are kept "
        f"in {out}: run the same command with --resume to continue"]
    log = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert [(entry["interrupted"], entry["shards_run"]) for entry in log] == [(True, 2)]
    return out


def test_sigterm_ends_every_worker_at_once_and_keeps_the_finished_shards(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    interrupt_and_check(tmp_path, "SIGTERM")


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("uninterrupted")
    subprocess.run([sys.executable, "-m", "marsnav.cli", *SHUTDOWN, "--out", str(out)], check=True,
                   capture_output=True, timeout=900)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "SIGKILL"])
def test_an_interrupted_campaign_resumes_to_the_uninterrupted_summary(how: str, tmp_path: Path,
                                                                      uninterrupted: Path) -> None:
    pytest.importorskip("mujoco")
    out = interrupt_and_check(tmp_path, how)
    resumed = subprocess.run([sys.executable, "-m", "marsnav.cli", *SHUTDOWN, "--out", str(out), "--resume"],
                             capture_output=True, text=True, timeout=900, start_new_session=True)
    assert resumed.returncode == 0, resumed.stderr
    assert results(out) == results(uninterrupted)
    run_info = json.loads((out / "summary.json").read_text())["run"]
    assert run_info["shards_run"] == 2 and run_info["shards_total"] == 4
