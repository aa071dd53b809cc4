"""Policy: a real tiny training run end to end, numpy-vs-SB3 equivalence, and bad input.

One module-scoped tiny training (a few thousand steps through ``marsnav train``) feeds every test
that needs a trained model, so the whole file stays well under a minute.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support import DEFAULT, MODELS_DIR, config, deployment_filter, documented_training

from marsnav.cli import main
from marsnav.compose import build_filter, rollout
from marsnav.env import RewardConfig, Scenario, ScenarioBatch
from marsnav.env.observation import ASSIGNMENT_OBSERVATION
from marsnav.policy.evaluation import straight_line_lower_bound_steps, summarize
from marsnav.policy.export import random_observations
from marsnav.policy.loading import PolicyFileError, load_policy, weights_sha256
from marsnav.policy.preprocessing import affine_scaling, features
from marsnav.system import ConfigError, SystemConfig

NO_FILTER = config(**{"filter.mode": "none"})
"""What ``marsnav train --no-filter`` trains under: the defaults with ``filter.mode: none``."""

TINY = ["--total-timesteps", "4096", "--n-envs", "8", "--n-steps", "128", "--batch-size", "256",
        "--n-epochs", "2", "--eval-freq", "2048", "--eval-episodes", "40", "--imitation-steps", "20",
        "--imitation-epochs", "2", "--no-progress-bar"]


def _train(tmp: Path, *extra: str) -> Path:
    assert main(["train", *TINY, "--runs-dir", str(tmp), *extra]) == 0
    runs = sorted(tmp.iterdir())
    assert len(runs) == 1
    return runs[0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``marsnav train --no-filter`` (tiny) then ``marsnav export``: the files of a real run."""
    root = tmp_path_factory.mktemp("tiny")
    run_dir = _train(root / "runs", "--no-filter", "--exp-name", "tiny", "--seed", "3")
    npz = root / "export" / "tiny.npz"
    assert main(["export", str(run_dir / "model.zip"), "--out", str(npz)]) == 0
    return {"run": run_dir, "zip": run_dir / "model.zip", "npz": npz, "json": npz.with_suffix(".json")}


def random_obs(n: int, seed: int = 0) -> np.ndarray:
    return random_observations(np.random.default_rng(seed), n, DEFAULT.env.map_size_m)


# -- the end-to-end run ------------------------------------------------------------------------
def test_train_writes_a_complete_run(trained: dict[str, Path]) -> None:
    run = trained["run"]
    assert re.fullmatch(r"tiny__3__\d{10}", run.name)
    for name in ("settings.json", "model.zip", "progress.csv", "eval.csv", "curve.png"):
        assert (run / name).is_file(), name
    saved = json.loads((run / "settings.json").read_text())
    assert saved["settings"]["seed"] == 3 and saved["config"]["filter"]["mode"] == "none"
    assert SystemConfig.from_dict(saved["config"]) == NO_FILTER
    assert saved["settings"]["reward"] == RewardConfig().to_dict()  # the weights it trained with
    # Periodic held-out evaluation: at the start, at 2048 steps and at the end, with rates.
    rows = (run / "eval.csv").read_text().strip().splitlines()
    header = rows[0].split(",")
    assert {"success_rate", "collision_rate", "timeout_rate", "out_of_bounds_rate",
            "intervention_rate"} <= set(header)
    assert len(rows) - 1 >= 3
    last = dict(zip(header, rows[-1].split(",")))
    rates = [float(last[k]) for k in ("success_rate", "collision_rate", "timeout_rate", "out_of_bounds_rate")]
    assert sum(rates) == pytest.approx(1.0)
    assert int(last["timesteps"]) == 4096
    assert "eval/success_rate" in (run / "progress.csv").read_text().splitlines()[0]


def test_exported_policy_matches_sb3_on_10000_random_observations(trained: dict[str, Path]) -> None:
    from stable_baselines3 import PPO

    model = PPO.load(trained["zip"], device="cpu")
    obs = random_obs(10_000, seed=7)
    expected = model.predict(obs, deterministic=True)[0]
    numpy_policy = load_policy(trained["npz"])
    np.testing.assert_allclose(numpy_policy.act(obs), expected, atol=1e-5, rtol=0)
    # One observation at a time gives the same answers, with shape (2,).
    for row in obs[:20]:
        single = numpy_policy.act(row)
        assert single.shape == (2,)
        np.testing.assert_allclose(single, model.predict(row, deterministic=True)[0], atol=1e-5, rtol=0)
    # The .zip loads (without unpickling) as the very same numpy network; both are real
    # functions of the observation.
    np.testing.assert_array_equal(load_policy(trained["zip"]).act(obs), numpy_policy.act(obs))
    assert np.std(expected, axis=0).min() > 1e-3


def test_metadata_records_what_deployment_needs(trained: dict[str, Path]) -> None:
    policy = load_policy(trained["npz"])
    meta = policy.metadata
    assert meta["config"]["filter"]["mode"] == "none"  # trained with --no-filter
    assert policy.config == NO_FILTER and build_filter(policy.config) is None
    assert meta["architecture"]["hidden"] == [64, 64] and meta["architecture"]["activation"] == "tanh"
    assert meta["observation_scaling"]["features"] and len(meta["observation_scaling"]["matrix"]) == 7
    bound = meta["training"]["settings"]["action_bound"]
    assert meta["action_postprocessing"]["clip"] == [-bound, bound] and bound > 1  # wide: the box only clips
    assert meta["training"]["seed"] == 3 and meta["training"]["eval_seed"] != 3
    assert meta["training"]["settings"]["reward"]["success_bonus"] > 0
    with np.load(trained["npz"], allow_pickle=False) as archive:
        assert weights_sha256({k: archive[k] for k in archive.files}) == meta["integrity"]["weights_sha256"]
    assert load_policy(trained["zip"]).config == NO_FILTER
    assert load_policy(trained["json"]).metadata == meta


def test_trained_policy_runs_in_the_batched_rollout(trained: dict[str, Path]) -> None:
    from marsnav.policy.evaluation import eval_scenarios

    policy = load_policy(trained["npz"])
    scenarios = eval_scenarios(64, 99, policy.config.env)
    batch = rollout("F0", policy, scenarios, policy.config)
    assert len(batch) == 64 and np.all(batch.steps >= 1)


def test_evaluate_prints_a_json_summary(trained: dict[str, Path], capsys: pytest.CaptureFixture[str],
                                        tmp_path: Path) -> None:
    out = tmp_path / "eval.json"
    code = main(["evaluate", "--policy", str(trained["npz"]), "--episodes", "60", "--seed", "11",
                 "--filter", "off", "--out", str(out)])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # Exit 1 exactly when an episode collided or left the map (the summary is written either way).
    assert code == (1 if summary["counts"]["collision"] + summary["counts"]["out_of_bounds"] else 0)
    assert summary == json.loads(out.read_text())
    assert summary["episodes"] == 60 and sum(summary["counts"].values()) == 60
    assert set(summary["counts"]) == {"collision", "out_of_bounds", "reached_target", "timeout"}
    for key in ("success_rate", "mean_time_s", "p95_time_s", "time_ratio_mean", "interventions_per_episode"):
        assert key in summary
    assert summary["interventions_per_episode"] == 0.0  # no filter, nothing to intervene


def test_evaluate_refuses_training_seed_and_a_config_that_switches_the_filter_off(
        trained: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["evaluate", "--policy", str(trained["npz"]), "--episodes", "5", "--seed", "3",
                 "--filter", "off"]) == 2  # usage errors: exit 2
    assert "trained with" in capsys.readouterr().err
    off = tmp_path / "off.yaml"
    off.write_text("filter: {mode: none}\n")
    assert main(["evaluate", "--policy", str(trained["npz"]), "--episodes", "5", "--seed", "4",
                 "--config", str(off), "--filter", "on"]) == 2
    assert "a policy runs without the safety filter only on an explicit --filter none" in capsys.readouterr().err


def test_a_policy_trained_without_a_filter_is_evaluated_with_the_deployment_filter(
        trained: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Its metadata says ``filter.mode: none``; the user's configuration (the defaults) has the
    deployment filter, and a policy may only add conservatism (issue 22)."""
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--policy", str(trained["npz"]), "--episodes", "8", "--seed", "4",
                 "--filter", "on", "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""
    summary = json.loads(out.read_text())
    assert summary["config"] == DEFAULT.to_dict() and summary["counts"]["collision"] == 0
    assert summary["filter"] == {"mode": "deployment", "set_by": "configuration"}


# -- bad input ---------------------------------------------------------------------------------
def _copy_export(trained: dict[str, Path], tmp_path: Path) -> Path:
    npz = tmp_path / "p.npz"
    npz.write_bytes(trained["npz"].read_bytes())
    npz.with_suffix(".json").write_text(trained["json"].read_text())
    return npz


def test_missing_files_are_named(trained: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=re.escape(str(tmp_path / "nope.npz"))):
        load_policy(tmp_path / "nope.npz")
    with pytest.raises(FileNotFoundError, match="nope.zip"):
        load_policy(tmp_path / "nope.zip")
    npz = _copy_export(trained, tmp_path)
    npz.with_suffix(".json").unlink()
    with pytest.raises(FileNotFoundError, match=re.escape(str(npz.with_suffix(".json")))):
        load_policy(npz)
    with pytest.raises(ValueError, match="expected an exported .npz"):
        load_policy(tmp_path / "policy.pt")


def test_wrong_hash_is_rejected(trained: dict[str, Path], tmp_path: Path) -> None:
    npz = _copy_export(trained, tmp_path)
    with np.load(npz, allow_pickle=False) as archive:
        arrays = {k: archive[k].copy() for k in archive.files}
    arrays["out_bias"][0] += 1e-3  # a tiny, plausible-looking tampering
    np.savez(npz, **arrays)
    with pytest.raises(PolicyFileError, match=r"p\.npz: the weights do not match the SHA-256 recorded in .*p\.json"):
        load_policy(npz)


def test_corrupt_files_are_rejected(trained: dict[str, Path], tmp_path: Path) -> None:
    npz = _copy_export(trained, tmp_path)
    data = bytearray(npz.read_bytes())
    npz.write_bytes(bytes(data[: len(data) // 2]))  # truncated download
    with pytest.raises(PolicyFileError, match=r"p\.npz are corrupt"):
        load_policy(npz)
    npz.write_bytes(b"definitely not a zip archive")
    with pytest.raises(PolicyFileError, match=r"p\.npz are corrupt"):
        load_policy(npz)
    npz.write_bytes(trained["npz"].read_bytes())
    npz.with_suffix(".json").write_text("{not json")
    with pytest.raises(PolicyFileError, match=r"p\.json is not valid JSON"):
        load_policy(npz)
    bad_zip = tmp_path / "model.zip"
    bad_zip.write_bytes(b"PK\x03\x04 garbage")
    with pytest.raises(PolicyFileError, match="model.zip"):
        load_policy(bad_zip)


def test_pickled_arrays_are_never_loaded(trained: dict[str, Path], tmp_path: Path) -> None:
    npz = _copy_export(trained, tmp_path)
    with np.load(npz, allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    arrays["out_bias"] = np.array([{"evil": 1}], dtype=object)
    np.savez(npz, **arrays)
    with pytest.raises(PolicyFileError, match="corrupt or not an .npz of plain arrays"):
        load_policy(npz)


@pytest.mark.parametrize("shape", [(6,), (3, 8), (2, 3, 7), ()])
def test_wrong_observation_shape_is_a_clear_value_error(trained: dict[str, Path], shape) -> None:
    for policy in (load_policy(trained["npz"]), load_policy(trained["zip"])):
        with pytest.raises(ValueError, match=re.escape("(7,) or (N, 7)")):
            policy.act(np.zeros(shape, dtype=np.float32))


def test_non_finite_observation_never_gives_an_action(trained: dict[str, Path]) -> None:
    obs = random_obs(4)
    obs[2, 4] = np.nan
    with pytest.raises(ValueError, match="finite"):
        load_policy(trained["npz"]).act(obs)


def test_export_of_a_missing_model_names_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(tmp_path / "absent.zip")]) == 1
    assert "absent.zip" in capsys.readouterr().err


# -- pieces ------------------------------------------------------------------------------------
def test_numpy_features_match_the_torch_extractor() -> None:
    import gymnasium as gym
    import torch

    from marsnav.policy.features import FixedAffineScaling

    matrix, offset = affine_scaling(DEFAULT.env.map_size_m)
    space = gym.spaces.Box(-np.inf, np.inf, (7,), np.float32)
    extractor = FixedAffineScaling(space, matrix.tolist(), offset.tolist())
    obs = random_obs(2000, seed=3)
    obs[0, 2:4] = obs[0, 0:2]  # rover exactly on the target: the direction must stay finite (0)
    ours = features(obs, matrix, offset)
    theirs = extractor(torch.as_tensor(obs)).numpy()
    assert ours.shape == (2000, len(ASSIGNMENT_OBSERVATION) + 2) and np.all(np.isfinite(ours))
    np.testing.assert_allclose(ours, theirs, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(ours[0, 7:], [0.0, 0.0])
    np.testing.assert_allclose(np.hypot(ours[1:, 7], ours[1:, 8]), 1.0, atol=1e-9)


def test_lower_bound_and_summary_on_a_hand_made_scenario() -> None:
    # Rover at x=2, target square spanning x in [19, 21]: 17 m to go = 34 steps, nothing in the way.
    scenario = Scenario([2.0, 12.5], [20.0, 12.5], [[10.0, 2.0], [10.0, 23.0]])
    batch_s = ScenarioBatch.stack([scenario])
    two_boulders = NO_FILTER.replace(**{"env.num_boulders": 2})
    assert straight_line_lower_bound_steps(batch_s, two_boulders.env).tolist() == [34]
    from marsnav.controllers import StraightLinePolicy

    batch = rollout("F0", StraightLinePolicy(), batch_s, two_boulders)
    summary = summarize(batch, batch_s, two_boulders.env)
    assert summary["counts"]["reached_target"] == 1
    assert summary["mean_time_s"] == 34.0 and summary["time_ratio_mean"] == 1.0


def test_every_setting_is_documented_and_validated() -> None:
    import dataclasses

    from marsnav.policy.train import TrainSettings
    from marsnav.policy.train_cli import field_docs

    for cls in (TrainSettings, RewardConfig):  # RewardConfig: the --reward-<weight> options
        docs = field_docs(cls)
        assert {f.name for f in dataclasses.fields(cls)} == set(docs), cls
        assert all(len(text) > 10 for text in docs.values())
    settings = TrainSettings()
    assert TrainSettings.from_dict(json.loads(json.dumps(settings.to_dict()))) == settings
    with pytest.raises(ValueError, match="eval_seed must differ"):
        TrainSettings(seed=5, eval_seed=5)
    with pytest.raises(ValueError, match="fidelity must be one of"):
        TrainSettings(fidelity="F2")
    with pytest.raises(ValueError, match="observation must be one of"):
        TrainSettings(observation="maybe")
    # The filter is the system configuration's now, validated by it.
    with pytest.raises(ConfigError, match="filter.mode must be one of"):
        config(**{"filter.mode": "maybe"})
    with pytest.raises(ValueError, match="unknown training setting"):
        TrainSettings.from_dict({"learning_rat": 1e-3})


def test_deployment_path_imports_no_torch_in_the_policy_modules() -> None:
    """The .npz loader, its features and the signature check are numpy + stdlib only (the
    signatures' cryptography is imported when a key is used, never at module level)."""
    root = Path(__file__).resolve().parents[1] / "marsnav" / "policy"
    # numpy-only marsnav modules (test_npz_loads_with_torch_unavailable imports them all with
    # torch and SB3 blocked): the observation layouts and the system configuration.
    # (io and warnings: the .zip reader's stdlib imports, at the top; file_format: the keys and
    # error loading and signing share, checked here too)
    allowed = {"__future__", "argparse", "base64", "binascii", "collections.abc", "dataclasses", "hashlib",
               "io", "json", "os", "warnings", "zipfile", "pathlib", "typing", "numpy", "numpy.typing",
               "marsnav.policy.preprocessing", "marsnav.policy.loading", "marsnav.policy.signing",
               "marsnav.policy.file_format", "marsnav.env.observation", "marsnav.system.config"}
    for name in ("loading.py", "preprocessing.py", "signing.py", "file_format.py"):
        tree = ast.parse((root / name).read_text())
        top_level = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
        modules = {a.name for n in top_level if isinstance(n, ast.Import) for a in n.names}
        modules |= {n.module for n in top_level if isinstance(n, ast.ImportFrom)}
        assert modules <= allowed, (name, modules - allowed)


def test_npz_loads_with_torch_unavailable(trained: dict[str, Path]) -> None:
    """Load and run the exported policy in a fresh interpreter where ``import torch`` fails."""
    block = "import sys; sys.modules['torch'] = None; sys.modules['stable_baselines3'] = None\n"
    code = block + (
        "from marsnav.policy import load_policy\n"
        f"p = load_policy({str(trained['npz'])!r})\n"
        "print(p.act([3.0, 4.0, 20.0, 20.0, 5.0, 1.0, 0.0]).tolist())\n"
        "assert p.config.filter.mode == 'none'\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert len(json.loads(result.stdout)) == 2


def test_filter_in_the_loop_run_records_the_filter(tmp_path: Path) -> None:
    run = _train(tmp_path, "--exp-name", "tinycbf", "--total-timesteps", "2048", "--eval-episodes", "20")
    policy = load_policy(run / "model.zip")
    meta = policy.metadata
    assert meta["config"] == DEFAULT.to_dict()  # the defaults: the deployment filter
    assert policy.config == DEFAULT and build_filter(policy.config) == deployment_filter()
    rebuilt = SystemConfig.from_dict(json.loads(json.dumps(meta["config"])))
    assert rebuilt.to_dict() == meta["config"]
    header, *rows = (run / "eval.csv").read_text().strip().splitlines()
    last = dict(zip(header.split(","), rows[-1].split(",")))
    assert float(last["collision_rate"]) == 0.0  # the filter guards more than the 2 m rule
    # Its filter comes back from the metadata for `marsnav evaluate --filter on`, at F0 and F1.
    for fidelity in ("F0", "F1"):
        out = tmp_path / f"{fidelity}.json"
        assert main(["evaluate", "--policy", str(run / "model.zip"), "--episodes", "16", "--seed", "8",
                     "--filter", "on", "--fidelity", fidelity, "--out", str(out)]) == 0
        summary = json.loads(out.read_text())
        assert summary["config"] == meta["config"] and summary["fidelity"] == fidelity
        assert summary["counts"]["collision"] == 0 and summary["episodes"] == 16


def test_bench_train_prints_one_json_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "train", "--n-envs", "4", "--rollouts", "1", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    result = json.loads(lines[-1])
    assert result["benchmark"] == "train" and result["filter"] == "deployment"
    assert result["timesteps_per_run"] == 4 * 128
    assert result["ratio"] == pytest.approx(result["batched_env_steps_per_s"] / result["dummy_vec_env_steps_per_s"])


def test_ship_copies_a_run_into_models_with_its_evaluation(trained: dict[str, Path], tmp_path: Path) -> None:
    from marsnav.policy.ship import ship

    summary = ship(trained["run"], "tiny", tmp_path, episodes=20, seed=5)
    for suffix in (".zip", ".npz", ".json", ".train.json", ".eval.json", ".curve.png"):
        assert (tmp_path / f"tiny{suffix}").is_file(), suffix
    assert list(summary["evaluations"]) == ["F0_filter_off"]  # trained without a filter
    entry = json.loads((tmp_path / "tiny.eval.json").read_text())["evaluations"]["F0_filter_off"]
    assert entry["episodes"] == 20 and entry["command"].startswith("marsnav evaluate --policy")
    assert load_policy(tmp_path / "tiny.npz").metadata["integrity"]["weights_sha256"] == \
        load_policy(trained["npz"]).metadata["integrity"]["weights_sha256"]


MODELS = MODELS_DIR
SHIPPED_TRAINING = documented_training()
"""The ``marsnav train`` arguments that reproduce each shipped policy (models/README.md)."""


def test_models_readme_documents_the_three_shipped_policies() -> None:
    assert sorted(SHIPPED_TRAINING) == ["ppo_cbf", "ppo_cbf_f1", "ppo_nofilter"]
    assert SHIPPED_TRAINING["ppo_cbf"] == []  # the defaults


@pytest.mark.parametrize("name", sorted(SHIPPED_TRAINING))
def test_shipped_models_are_consistent(name: str) -> None:
    """The committed policies: the .npz is the .zip, trained by the documented command with
    today's defaults, evaluated held out."""
    import argparse

    from stable_baselines3 import PPO

    from marsnav.policy import train_cli

    policy = load_policy(MODELS / f"{name}.npz")
    obs = random_observations(np.random.default_rng(11), 10_000, DEFAULT.env.map_size_m,
                              heading=len(policy.observation_names) > len(ASSIGNMENT_OBSERVATION))
    expected = PPO.load(MODELS / f"{name}.zip", device="cpu").predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(policy.act(obs), expected, atol=1e-5, rtol=0)
    train_json = json.loads((MODELS / f"{name}.train.json").read_text())
    assert SystemConfig.from_dict(train_json["config"]) == policy.config
    arguments = SHIPPED_TRAINING[name]
    assert policy.config == (NO_FILTER if "--no-filter" in arguments else DEFAULT)
    # `marsnav train ARGUMENTS` with today's defaults trains this very policy (where the runs go
    # and the progress bar change nothing that is learned).
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    documented = train_cli.settings_from_args(parser.parse_args(arguments)).to_dict()
    recorded = dict(train_json["settings"])
    for unlearned in ("runs_dir", "progress_bar"):
        documented.pop(unlearned), recorded.pop(unlearned)
    assert recorded == documented
    evaluations = json.loads((MODELS / f"{name}.eval.json").read_text())["evaluations"]
    for entry in evaluations.values():
        assert entry["episodes"] == 10_000 and entry["seed"] != policy.metadata["training"]["seed"]
    assert (MODELS / f"{name}.curve.png").stat().st_size > 10_000


def test_runs_started_in_the_same_second_get_their_own_directories(tmp_path: Path, monkeypatch) -> None:
    import marsnav.policy.train as train_module
    from marsnav.policy.train import TrainSettings, new_run_dir

    monkeypatch.setattr(train_module.time, "time", lambda: 1_800_000_000.5)
    settings = TrainSettings(runs_dir=str(tmp_path), exp_name="sweep", seed=2)
    first, second = new_run_dir(settings), new_run_dir(settings)
    assert first.name == "sweep__2__1800000000" and second.name == "sweep__2__1800000001"
    assert first.is_dir() and second.is_dir()
