"""Campaigns: seeding independent of sharding, consistency checks, backends, resume, CLI."""

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from support import PREFER_PYTHONPATH

from marsnav.cli import main
from marsnav.compose import build_filter, rollout
from marsnav.controllers import StraightLinePolicy
from marsnav.env import sample_scenarios
from marsnav.env.observation import ASSIGNMENT_OBSERVATION, HEADING_OBSERVATION
from marsnav.loop.tracker import EpisodeTracker
from marsnav.system import SystemConfig
from marsnav.verification import cli as verify_cli
from marsnav.verification import plots, shard, store
from marsnav.verification.campaign import (
    campaign_shards,
    load_row,
    run_campaign,
    worst_trajectories,
)
from marsnav.verification.cli import resolve_policy
from marsnav.verification.report import markdown_table
from marsnav.verification.shard import WORST_PER_SHARD, campaign_scenarios
from marsnav.verification.spec import CampaignSpec, PolicySpec, Row, filter_kind_for, row_config
from marsnav.verification.summary import (
    OracleSummary,
    RowSummary,
    chord_factor,
    faster_than_oracle,
    worst_episodes,
)

STRAIGHT = PolicySpec("straight_line")
SHARDS = {"F0": 100, "F1": 100, "F2": 20}


def small_spec(episodes=300, rows=None, seed=7):
    rows = rows or (Row(STRAIGHT, "F0", "off"), Row(STRAIGHT, "F0", "assignment"),
                    Row(STRAIGHT, "F1", "deployment"))
    return CampaignSpec(rows=tuple(rows), episodes=episodes, seed=seed, shard_sizes=dict(SHARDS), block_size=200)


def results(summary):
    return {k: v for k, v in summary.items() if k != "run"}


def test_scenario_i_does_not_depend_on_sharding():
    whole = campaign_scenarios(3, 0, 25, 10, sample_scenarios.__defaults__[0])
    parts = [campaign_scenarios(3, lo, min(lo + 7, 25), 10, sample_scenarios.__defaults__[0])
             for lo in range(0, 25, 7)]
    for name in ("rover", "target", "boulders"):
        np.testing.assert_array_equal(getattr(whole, name), np.concatenate([getattr(p, name) for p in parts]))
    block1 = sample_scenarios(np.random.default_rng([3, 1]), 10)
    np.testing.assert_array_equal(whole.rover[10:20], block1.rover)


def test_chord_factor():
    assert chord_factor(2.0, 0.5) == pytest.approx(1.0026226, abs=1e-6)
    assert chord_factor(2.65, 0.5) < chord_factor(2.0, 0.5)
    assert chord_factor(2.0, 1e-6) == pytest.approx(1.0)
    flags = faster_than_oracle(np.array([10.0, 9.99, 9.9]), np.array([10.0, 10.0, 10.0]), chord_factor(2.0, 0.5))
    assert flags.tolist() == [False, False, True]


def test_spec_rejects_bad_input():
    with pytest.raises(ValueError, match="divisor"):
        CampaignSpec(rows=(Row(STRAIGHT, "F0", "off"),), episodes=10, seed=0, shard_sizes={"F0": 7})
    with pytest.raises(ValueError, match="duplicate"):
        CampaignSpec(rows=(Row(STRAIGHT, "F0", "off"),) * 2, episodes=10, seed=0)
    with pytest.raises(ValueError, match="fidelity"):
        CampaignSpec(rows=(Row(STRAIGHT, "F9", "off"),), episodes=10, seed=0)
    with pytest.raises(ValueError, match="episodes"):
        CampaignSpec(rows=(Row(STRAIGHT, "F0", "off"),), episodes=0, seed=0)


def test_worst_episodes_order():
    arrays = {"event": np.array([3, 4, 1, 3, 2]), "min_segment_clearance_m": np.array([0.5, 2.0, 0.9, 0.1, 1.0])}
    assert worst_episodes(arrays, 5) == [2, 4, 1, 3, 0]


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return out, run_campaign(small_spec(), out, workers=1, progress=False, plots=True, worst=3)


def test_campaign_figures_are_consistent(serial_run):
    out, summary = serial_run
    assert summary["marsnav_version"]
    assert summary["campaign"]["seed"] == 7
    # the rows are typed results written from one to_dict: each reads back as itself, key order kept
    written = json.loads((out / "summary.json").read_text())
    for row in written["rows"]:
        assert list(RowSummary.from_dict(row).to_dict().items()) == list(row.items())
    assert list(OracleSummary.from_dict(written["oracle"]).to_dict().items()) == list(written["oracle"].items())
    with pytest.raises(ValueError, match="unknown nonsense"):
        RowSummary.from_dict({**written["rows"][0], "nonsense": 1})
    off, on, f1 = summary["rows"]
    for row in summary["rows"]:
        assert sum(row["counts"].values()) == row["episodes"] == 300
        assert row["faster_than_oracle"] == 0
        assert row["time_over_oracle"]["min"] >= 1 / chord_factor(2.0, 0.5) - 1e-9
        lo, hi = row["success_wilson95"]
        assert lo <= row["success_rate"] <= hi
    # The filter turns a straight line that hits boulders into one that never does.
    assert off["counts"]["collision"] > 30
    assert on["counts"]["collision"] == 0 and f1["counts"]["collision"] == 0
    assert on["min_clearance_m"]["min"] >= 1.0 - 1e-9
    assert on["collision_cp95_upper"] == pytest.approx(1 - 0.05 ** (1 / 300))
    assert f1["filter_config"]["guarded_radius_m"] > 2.5
    # Each filter row also has the oracle around its own guarded disks: never faster at F0, and
    # a longer yardstick than the common 2 m oracle.
    assert "time_over_filter_oracle" not in off
    assert on["filter_oracle_radius_m"] == pytest.approx(2.0) and on["faster_than_filter_oracle"] == 0
    assert f1["filter_oracle_radius_m"] == pytest.approx(f1["filter_config"]["guarded_radius_m"])
    assert f1["time_over_filter_oracle"]["mean"] < f1["time_over_oracle"]["mean"]
    assert len(list((out / "shards").glob("oracle_R2.6*.npz"))) == 2
    assert "deployment" in f1["label"] and "assignment" in on["label"]
    assert summary["oracle"]["counts"]["unreachable"] == 0
    on_disk = json.loads((out / "summary.json").read_text())
    assert results(on_disk) == json.loads(json.dumps(results(summary)))
    for name in ("table.md", "outcomes.png", "time_ratio.png", "clearance.png", "worst_episodes.png"):
        assert (out / name).stat().st_size > 0


def test_episodes_match_a_direct_rollout(serial_run):
    """The campaign's numbers are the rollout's numbers on the campaign's scenarios."""
    _, summary = serial_run
    scenarios = campaign_scenarios(7, 0, 300, 200, small_spec().config.env)
    direct = rollout("F0", StraightLinePolicy(), scenarios, SystemConfig().replace(**{"filter.mode": "none"}))
    assert summary["rows"][0]["counts"] == direct.counts()


def test_worst_episodes_figure_shows_the_trajectories_the_shards_stored(serial_run):
    """Each row's worst episode over the whole row, with the trajectory its shard kept, which is
    that episode's trajectory (the same rollout again gives it)."""
    out, _ = serial_run
    spec = small_spec()
    found = worst_trajectories(spec, out, 3)
    assert [item["row"] for item in found] == list(spec.rows)
    shards = spec.shards()
    for item in found:
        row, index = item["row"], item["index"]
        row_shards = [s for s in shards if s.row == row]
        arrays = load_row(out, row_shards)
        assert worst_episodes(arrays, 1) == [index]  # the row's worst, not only its shard's
        (holder,) = [s for s in row_shards if s.lo <= index < s.hi]
        stored = store.load_shard(out, holder)
        assert len(stored["worst_index"]) == WORST_PER_SHARD
        (j,) = np.flatnonzero(stored["worst_index"] == index)
        np.testing.assert_array_equal(item["trajectory"], stored[f"worst_trajectory_{j}"])
        scenarios = campaign_scenarios(spec.seed, index, index + 1, spec.block_size, spec.config.env)
        again = rollout(row.fidelity, StraightLinePolicy(), scenarios, row_config(row, spec.config),
                        record_trajectories=True)
        np.testing.assert_array_equal(item["trajectory"], again.trajectories[0])
        assert item["steps"] == int(again.steps[0]) == len(item["trajectory"]) - 1
        assert item["clearance"] == float(arrays["min_segment_clearance_m"][index])


def test_plots_never_rerun_a_rollout(serial_run, tmp_path, monkeypatch):
    """Redrawing a finished campaign's figures (a resume with every shard done) runs no episode:
    the worst-episodes grid is drawn from the stored trajectories."""
    out, serial = serial_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "worst_episodes.png").unlink()

    def no_rollout(*args, **kwargs):
        raise AssertionError("a rollout ran while drawing the figures")

    monkeypatch.setattr(EpisodeTracker, "step", no_rollout)
    drawn = {}
    real_write_plots = plots.write_plots

    def spy(spec, summary, rows, worst, out_dir):
        drawn["worst"] = worst
        return real_write_plots(spec, summary, rows, worst, out_dir)

    monkeypatch.setattr(plots, "write_plots", spy)
    resumed = run_campaign(small_spec(), copy, resume=True, workers=1, progress=False, plots=True, worst=3)
    assert resumed["run"]["shards_run"] == 0
    assert results(resumed) == results(serial)
    assert (copy / "worst_episodes.png").stat().st_size > 0
    expected = worst_trajectories(small_spec(), out, 3)
    assert [(w["row"], w["index"]) for w in drawn["worst"]] == [(w["row"], w["index"]) for w in expected]
    for got, want in zip(drawn["worst"], expected):
        np.testing.assert_array_equal(got["trajectory"], want["trajectory"])


def test_markdown_table_has_every_row(serial_run):
    _, summary = serial_run
    table = markdown_table(summary)
    lines = [line for line in table.splitlines() if line.startswith("| F") or line.startswith("| –")]
    assert len(lines) == len(summary["rows"]) + 1
    assert "oracle" in lines[-1]
    assert f"{summary['rows'][0]['counts']['collision']:,}" in lines[0]


def test_local_processes_give_identical_results(serial_run, tmp_path):
    _, serial = serial_run
    parallel = run_campaign(small_spec(), tmp_path, workers=2, progress=False, plots=False)
    assert results(parallel) == results(serial)


def test_local_workers_take_the_jobs_lazily():
    """Jobs are handed to the pool a few at a time (a campaign of any size is a generator of
    jobs, never a list of every task at once), with the same arrays as the serial run."""
    from marsnav.verification import backends

    spec = small_spec(episodes=1000, rows=(Row(STRAIGHT, "F0", "off"),))
    shards = list(campaign_shards(spec))
    assert len(shards) == 15  # 5 oracle blocks of 200 and 10 row shards of 100
    pulled = []

    def jobs():
        for s in shards:
            pulled.append(s)
            yield (s, spec.seed, spec.block_size, spec.config, spec.oracle_radius)

    results_by_key, pulled_at_first = {}, None
    for s, arrays in backends.run_local(jobs(), workers=2):
        if pulled_at_first is None:
            pulled_at_first = len(pulled)
        results_by_key[s.key] = arrays
    assert pulled_at_first <= 2 * backends.IN_FLIGHT_PER_WORKER * 2 < len(shards)
    assert len(results_by_key) == len(shards)
    for s, arrays in backends.run_serial((s, spec.seed, spec.block_size, spec.config, spec.oracle_radius)
                                         for s in shards[:3]):
        for name, array in arrays.items():
            np.testing.assert_array_equal(array, results_by_key[s.key][name])


def test_resume_after_interruption_gives_identical_results(serial_run, tmp_path):
    _, serial = serial_run
    seen = []

    def interrupt(shard):
        seen.append(shard)
        if len(seen) == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(small_spec(), tmp_path, workers=1, progress=False, plots=False, on_shard=interrupt)
    assert len(list((tmp_path / "shards").glob("*.npz"))) == 4
    with pytest.raises(ValueError, match="--resume"):
        run_campaign(small_spec(), tmp_path, workers=1, progress=False, plots=False)
    resumed = run_campaign(small_spec(), tmp_path, resume=True, workers=1, progress=False, plots=False)
    assert resumed["run"]["shards_run"] == resumed["run"]["shards_total"] - 4 == len(campaign_shards(small_spec())) - 4
    assert results(resumed) == results(serial)
    history = resumed["run"]["invocations"]
    assert [h["interrupted"] for h in history] == [True, False]
    assert [h["shards_run"] for h in history] == [4, resumed["run"]["shards_total"] - 4]


def test_resume_refuses_another_campaign(tmp_path):
    run_campaign(small_spec(episodes=100), tmp_path, workers=1, progress=False, plots=False)
    with pytest.raises(ValueError, match="different campaign"):
        run_campaign(small_spec(episodes=100, seed=8), tmp_path, resume=True, workers=1, progress=False)


def test_ray_local_mode_gives_identical_results(tmp_path):
    ray = pytest.importorskip("ray")
    spec = small_spec(episodes=200, rows=(Row(STRAIGHT, "F0", "assignment"),))
    serial = run_campaign(spec, tmp_path / "serial", workers=1, progress=False, plots=False)
    try:
        on_ray = run_campaign(spec, tmp_path / "ray", workers=1, use_ray=True, ray_address="local",
                              progress=False, plots=False)
    finally:
        ray.shutdown()
    assert not ray.is_initialized()
    assert results(on_ray) == results(serial)
    assert on_ray["run"]["backend"] == "ray local"


def test_cli_writes_summary_table_and_plots(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["verify", "--policies", "straight_line", "random", "--fidelity", "F0", "--filter", "off",
                 "--episodes", "120", "--shard-size", "40", "--seed", "3", "--out", str(out),
                 "--workers", "1", "--no-progress", "--worst", "2"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["key"] for r in summary["rows"]] == ["F0-straight_line-off", "F0-random-off"]
    assert summary["campaign"]["shard_sizes"]["F0"] == 40
    assert (out / "table.md").read_text().startswith("| fidelity")
    assert "oracle" in capsys.readouterr().out
    # A policy name that names nothing is a usage error: exit 2, one line, no folder left behind.
    assert main(["verify", "--policies", "nonsense", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "unknown policy 'nonsense'" in err[0], err
    assert not (tmp_path / "x").exists()


def test_the_grid_reference_covers_the_map_of_the_rules_it_is_given():
    """A 30 m map: the way round the disk lies beyond 25 m (the default map), so the lattice finds
    it only when it covers the map the rules give it (and then agrees with the oracle)."""
    from marsnav.verification.grid import grid_path_length
    from marsnav.verification.oracle import oracle_lengths

    rules = SystemConfig().env.replace(map_size_m=30.0)
    start, target, centres = np.array([27.0, 20.0]), np.array([27.0, 28.0]), np.array([[26.5, 23.5]])
    exact = float(oracle_lengths(start, target, centres, 2.0, rules.target_half_size_m, rules.map_size_m))
    grid = grid_path_length(start, target, centres, 2.0, spacing=0.25, reach=5, rules=rules)
    assert exact <= grid + 1e-9 and grid <= 1.01 * exact
    assert grid_path_length(start, target, centres, 2.0, spacing=0.25, reach=5) == np.inf  # a 25 m map


NATIVE_DIR = store.PACKAGE_DIR.parent / "native" / "dart_plant"


def _copy_package(site):
    """A copy of the installed package in ``site/marsnav``, with the DART plant's sources beside
    it as in the checkout (``site/native/dart_plant``, no build); returns the package copy."""
    copy = site / "marsnav"
    shutil.copytree(store.PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    if NATIVE_DIR.is_dir():
        shutil.copytree(NATIVE_DIR, site / "native" / "dart_plant", ignore=shutil.ignore_patterns("build"))
    return copy


def _hashes(package_dir, edit=None):
    """``source_sha256`` of the rollout's and the oracle's sources in a copy of the installed
    package, after ``edit(copy)``, with the source lists derived from the copy's own imports;
    uncached (each copy is hashed afresh)."""
    copy = _copy_package(package_dir)
    if edit is not None:
        edit(copy)
    return tuple(store.source_sha256.__wrapped__(sources(copy), copy)
                 for sources in (store.rollout_sources, store.oracle_sources))


def _append(relative):
    def edit(copy):
        with open(copy / relative, "a", encoding="utf-8") as handle:
            handle.write("\n# changed\n")
    return edit


def _new_module_imported_by_the_plant(copy):
    (copy / "sim" / "new_part.py").write_text("X = 1\n")
    _append("sim/plant.py")(copy)
    with open(copy / "sim" / "plant.py", "a", encoding="utf-8") as handle:
        handle.write("from marsnav.sim.new_part import X  # noqa: E402\n")


@pytest.mark.parametrize("edit, rollout_changes, oracle_changes", [
    (_append("verification/plots.py"), False, False),
    (_append("verification/report.py"), False, False),
    (_append("cli.py"), False, False),
    (_append("system/io.py"), True, False),  # marsnav.system imports it: every row process runs it
    # the shard keeps the worst episodes summary.worst_episodes picks, and imports the oracle
    (_append("verification/summary.py"), True, False),
    (_append("verification/oracle.py"), True, True),
    (_append("safety/barriers.py"), True, False),
    (_append("policy/loading.py"), True, False),
    (_append("env/rules.py"), True, False),
    (_append("env/scenario.py"), True, True),
    (_append("verification/shard.py"), True, True),
    # issue 21: the world writer and the rover shape every F2 world, the DART plant's C++ its physics
    (_append("sdf/world.py"), True, False),
    (_append("rover_spec.py"), True, False),
    pytest.param(_append("../native/dart_plant/src/marsnav_dart.cpp"), True, False,
                 marks=pytest.mark.skipif(not NATIVE_DIR.is_dir(), reason="no DART plant sources")),
    pytest.param(_append("../native/dart_plant/CMakeLists.txt"), True, False,
                 marks=pytest.mark.skipif(not NATIVE_DIR.is_dir(), reason="no DART plant sources")),
    (_new_module_imported_by_the_plant, True, False),
    (lambda copy: (copy / "sim" / "unused_part.py").write_text("X = 1\n"), False, False),
])
def test_the_code_hash_follows_exactly_the_sources_that_shape_a_shard(edit, rollout_changes, oracle_changes,
                                                                      tmp_path):
    installed = (store.source_sha256(store.ROLLOUT_SOURCES), store.source_sha256(store.ORACLE_SOURCES))
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    assert _hashes(tmp_path / "a") == installed  # a copy of the package hashes as the package
    rollout, oracle = _hashes(tmp_path / "b", edit)
    assert (rollout != installed[0], oracle != installed[1]) == (rollout_changes, oracle_changes)


_IMPORTED_BY_ROLLOUTS = """
import json, sys
from marsnav.system import SystemConfig
from marsnav.verification.shard import make_policy, run_shard
from marsnav.verification.spec import PolicySpec, Row, Shard
short = SystemConfig().replace(**{"env.max_steps": 3})
for fidelity in sys.argv[2:]:
    for name in ("straight_line", "tangent", "random"):
        for kind in ("off", "deployment"):
            run_shard(Shard(Row(PolicySpec(name), fidelity, kind), 0, 1), 0, 20, short, 2.0)
run_shard(Shard(None, 0, 1), 0, 20, short, 2.0)
make_policy(PolicySpec("learned", sys.argv[1]), 0, 0, short)
print(json.dumps(sorted(m.__file__ for n, m in sys.modules.items()
                        if n.startswith("marsnav") and getattr(m, "__file__", None))))
"""


def test_the_hashed_sources_cover_every_module_a_rollout_imports(tmp_path):
    """The derived list is checked against the real thing: a fresh process runs row shards of
    every baseline at every fidelity this machine has (F2 needs MuJoCo, F2-dart the DART
    library), an oracle shard and a learned policy's loading; every module of the package it
    imported is among the hashed sources."""
    from marsnav.sim import dart

    fidelities = ["F0", "F1"]
    if importlib.util.find_spec("mujoco") is not None:
        fidelities.append("F2")
    try:
        dart.library()
        fidelities.append("F2-dart")
    except dart.DartUnavailable:
        pass
    model = store.PACKAGE_DIR.parent / "models" / "ppo_cbf_f1.npz"
    if not model.is_file():
        pytest.skip("no shipped model")
    done = subprocess.run([sys.executable, "-c", _IMPORTED_BY_ROLLOUTS, str(model), *fidelities],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    imported = {os.path.relpath(path, store.PACKAGE_DIR).replace(os.sep, "/")
                for path in json.loads(done.stdout.splitlines()[-1])}
    assert "sdf/world.py" in imported and "rover_spec.py" in imported
    assert imported - set(store.ROLLOUT_SOURCES) == set()
    if "F2-dart" in fidelities:
        assert {"../native/dart_plant/src", "../native/dart_plant/include"} <= set(store.ROLLOUT_SOURCES)


def test_resume_redoes_the_f2_shards_after_the_world_writer_changed(tmp_path):
    """Issue 21, end to end: a real F2 campaign run by a copy of the package, the copy's world
    writer edited (a comment: the numbers stay), then ``--resume``: the F2 shard is redone with
    one warning (its key records other sources), the oracle's is kept, the numbers are the same.
    Before the fix the world writer was not hashed and the stale shard was reused silently."""
    pytest.importorskip("mujoco")
    site = tmp_path / "site"
    copy = _copy_package(site)
    short = tmp_path / "short.yaml"
    short.write_text("env: {max_steps: 3}\n")
    out = tmp_path / "campaign"
    argv = ["verify", "--policies", "straight_line", "--fidelity", "F2", "--filter", "off", "--episodes", "1",
            "--shard-size", "1", "--workers", "1", "--no-plots", "--no-progress", "--config", str(short),
            "--out", str(out)]

    def marsnav_of_the_copy(*extra):
        program = (PREFER_PYTHONPATH + "import marsnav\nassert marsnav.__file__.startswith(sys.argv[1])\n"
                   f"from marsnav.cli import main\nsys.exit(main({[*argv, *extra]!r}))\n")
        return subprocess.run([sys.executable, "-c", program, str(copy)], cwd=tmp_path, capture_output=True,
                              text=True, env={**os.environ, "PYTHONPATH": str(site)}, timeout=600)

    first = marsnav_of_the_copy()
    assert first.returncode == 0 and first.stderr == "", first.stderr
    before = json.loads((out / "summary.json").read_text())
    _append("sdf/world.py")(copy)
    second = marsnav_of_the_copy("--resume")
    assert second.returncode == 0, second.stderr
    (stale,) = list((out / "shards").glob("F2-*.npz"))
    assert second.stderr.splitlines() == [
        f"marsnav verify: warning: shard {stale} was computed by another version of marsnav (its key "
        f"differs in code.sources_sha256); it is redone (the file is kept as "
        f"{out / 'shards' / 'rejected' / stale.stem}.1.npz)"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["shards_run"] == 1 and summary["run"]["shards_total"] == 2
    assert [h["shards_run"] for h in summary["run"]["invocations"]] == [2, 1]
    assert results(summary) == results(before)  # the same numbers: the edit was a comment


def test_cli_rejects_a_missing_model(tmp_path, capsys):
    code = main(["verify", "--policies", "ppo_cbf", "--models-dir", str(tmp_path), "--out", str(tmp_path / "o")])
    assert code == 1
    assert "ppo_cbf.npz do not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_f0_straight_line_with_filter_at_scale(tmp_path):
    """10⁵ episodes of the go-to-goal CBF baseline at F0 with the assignment's filter.

    Regression guard: an earlier filter build let the straight line end 2e-16..4e-16 m inside
    the guarded circle from rounding, which the env's strict rule counts as a collision (7 of
    10⁵ with this seed). The campaign reports such touches as collisions, with their depth.
    """
    spec = CampaignSpec(rows=(Row(STRAIGHT, "F0", "assignment"),), episodes=100_000, seed=1)
    summary = run_campaign(spec, tmp_path, workers=2, progress=False, plots=False)
    row = summary["rows"][0]
    assert row["faster_than_oracle"] == 0
    assert row["counts"]["reached_target"] > 0.99 * 100_000
    assert row["counts"]["collision"] == 0, row["collision_depth_m"]
    assert row["collision_cp95_upper"] == pytest.approx(1 - 0.05 ** 1e-5)
    assert row["min_clearance_m"]["min"] >= 1.0 - 1e-12


def test_f2_rows_run_and_report_contacts(tmp_path):
    pytest.importorskip("mujoco")
    spec = CampaignSpec(rows=(Row(STRAIGHT, "F2", "off"),), episodes=2, seed=0,
                        shard_sizes={"F0": 100, "F1": 100, "F2": 1}, block_size=200)
    summary = run_campaign(spec, tmp_path, workers=1, progress=False, plots=False)
    row = summary["rows"][0]
    assert sum(row["counts"].values()) == 2
    assert "contacts" in row["extra_totals"]
    assert not any("wall_time" in name for name in row["extra_totals"])  # timing is not a result
    assert "ep. with contact" in markdown_table(summary)


@pytest.mark.slow
def test_killed_campaign_resumes_to_identical_numbers(tmp_path):
    """SIGKILL a real `marsnav verify` mid-run; --resume then matches an uninterrupted run."""
    args = ["verify", "--policies", "straight_line", "--fidelity", "F0", "F1", "--episodes", "2000",
            "--shard-size", "100", "--seed", "5", "--workers", "1", "--no-progress", "--no-plots"]
    command = [sys.executable, "-m", "marsnav.cli", *args]
    killed = tmp_path / "killed"
    process = subprocess.Popen([*command, "--out", str(killed)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((killed / "shards").glob("*.npz"))) < 8:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    done = len(list((killed / "shards").glob("*.npz")))
    assert 8 <= done < 41, done
    subprocess.run([*command, "--out", str(killed), "--resume"], check=True, capture_output=True)
    subprocess.run([*command, "--out", str(tmp_path / "whole")], check=True, capture_output=True)
    a = json.loads((killed / "summary.json").read_text())
    b = json.loads((tmp_path / "whole" / "summary.json").read_text())
    assert a["run"]["shards_run"] < a["run"]["shards_total"]
    assert results(a) == results(b)


class _ToyLearned:
    """Stands in for a loaded exported policy (the .npz format belongs to marsnav.policy): heads
    for the target, with the fields a campaign reads (its training configuration, weights hash)."""

    observation_names = ASSIGNMENT_OBSERVATION

    def __init__(self, trained_config: SystemConfig, sha="a" * 64):
        self.config = trained_config
        self.sha256 = sha
        self.metadata = {"config": trained_config.to_dict()}

    def act(self, obs):
        obs = np.asarray(obs, dtype=np.float64)
        return np.clip(obs[..., 2:4] - obs[..., 0:2], -1, 1)


def test_learned_policy_rows_use_their_training_filter(tmp_path, monkeypatch):
    trained = SystemConfig()  # the deployment filter, as ppo_cbf was trained
    loaded = {"policy": _ToyLearned(trained)}
    monkeypatch.setattr(verify_cli, "load_policy", lambda path: loaded["policy"])  # resolve_policy
    monkeypatch.setattr(shard, "load_policy", lambda path: loaded["policy"])  # the shards
    shard._load_learned.cache_clear()
    model = tmp_path / "toy.npz"
    spec_policy = resolve_policy(f"toy={model}", tmp_path)
    assert spec_policy.path == str(model.resolve()) and spec_policy.sha256 == "a" * 64
    assert spec_policy.trained_config == trained.to_dict() and spec_policy.trained_with_filter
    trained_clearance = SystemConfig.from_dict(spec_policy.trained_config).derived.filter_clearance_m
    assert trained_clearance > 1.5
    rows = tuple(Row(spec_policy, f, filter_kind_for(spec_policy, f)) for f in ("F0", "F1"))
    assert [r.filter_kind for r in rows] == ["training", "training"]
    spec = CampaignSpec(rows=rows, episodes=100, seed=2, shard_sizes=dict(SHARDS), block_size=200)
    summary = run_campaign(spec, tmp_path / "run", workers=1, progress=False, plots=False)
    for row in summary["rows"]:
        assert row["counts"]["collision"] == 0
        assert f"training, R = {trained.derived.guarded_radius_m:.2f}" in row["label"]
        assert row["filter_config"]["clearance_m"] == pytest.approx(trained_clearance)
        assert row["filter_config"] == pytest.approx(build_filter(trained).to_dict() | {
            "guarded_radius_m": trained.derived.guarded_radius_m})
    # Same name, other weights: a resumed campaign must not mix results of two models.
    loaded["policy"] = _ToyLearned(trained, sha="b" * 64)
    shard._load_learned.cache_clear()
    with pytest.raises(ValueError, match="model changed"):
        run_campaign(spec, tmp_path / "other", workers=1, progress=False, plots=False)
    shard._load_learned.cache_clear()


def test_default_campaign_runs_every_shipped_policy_and_no_f0_row_for_a_heading_policy(tmp_path) -> None:
    """``marsnav verify`` with no ``--policies``: the baselines and every shipped model; a policy
    that reads its heading gets F1 rows only (F0 has no heading)."""
    import argparse

    from marsnav.verification.cli import DEFAULT_POLICIES, add_arguments, build_spec
    from marsnav.verification.spec import LEARNED_POLICIES

    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default=None)
    add_arguments(parser)
    spec = build_spec(parser.parse_args(["--fidelity", "F0", "F1", "--filter", "on"]))
    assert set(LEARNED_POLICIES) <= set(DEFAULT_POLICIES) and "tangent" in DEFAULT_POLICIES
    keys = {row.key for row in spec.rows}
    assert {f"F1-{name}-training" for name in ("ppo_cbf", "ppo_cbf_f1")} <= keys
    assert "F0-ppo_cbf-training" in keys and not any(k.startswith("F0-ppo_cbf_f1") for k in keys)
    heading = next(row.policy for row in spec.rows if row.policy.name == "ppo_cbf_f1")
    assert heading.needs_heading and heading.observation == HEADING_OBSERVATION


def test_a_policy_trained_at_f0_executes_by_the_campaigns_rule() -> None:
    """Training at F0 fixes no execution rule: its F1 rows take the campaign's ``rover`` section
    (and the margin derived from it); a policy trained at F1 keeps its own."""
    trained = SystemConfig()
    campaign = SystemConfig().replace(**{"rover.execution": "assignment", "rover.align_tolerance_deg": 1.0})
    for fidelity, expected in (("F0", campaign.rover), ("F1", trained.rover)):
        policy = PolicySpec("p", "p.npz", "a" * 64, trained.to_dict(), trained_fidelity=fidelity)
        config = row_config(Row(policy, "F1", filter_kind_for(policy, "F1")), campaign)
        assert config.rover == expected and config.filter == trained.filter
    assert campaign.derived.guarded_radius_m > trained.derived.guarded_radius_m  # the heading term
