"""Enforced safety assumptions: a policy file can add conservatism, never remove it; signatures.

Issue 22: a policy's metadata (its training configuration) used to be the configuration every
command ran it with, and its SHA-256 seal, which anyone can recompute, was the only check: a
re-sealed ``filter.mode: none`` ran unfiltered. Here the shipped policies and crafted ones
(metadata edited to no filter, smaller margins, a higher speed, then re-sealed with ``seal()``)
are resolved by every command that runs a policy (``sim``, ``evaluate``, ``deploy``'s node
parameters, the campaign rows, the ROS node's rule), and run end to end through ``marsnav
evaluate`` and ``marsnav sim``; ``--filter none`` is the only way to run unfiltered, and says so;
with trusted keys an unsigned, foreign-signed or re-sealed policy is refused in one line.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marsnav.cli import main
from marsnav.env.scenario import Scenario
from marsnav.policy.loading import PolicyFileError, load_policy, seal
from marsnav.system.config import SystemConfig
from marsnav.system.io import read_user_config, resolve_config
from marsnav.system.safety_settings import (
    FILTER_STRENGTH,
    SAFETY_ORDER,
    conservative_config,
    parameter_config,
)

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
SHIPPED = ("ppo_cbf", "ppo_cbf_f1", "ppo_nofilter")
DEFAULT = SystemConfig()
pytestmark = pytest.mark.skipif(not all((MODELS / f"{n}.npz").is_file() for n in SHIPPED),
                                reason="needs the shipped models/*.npz")

LESS_SAFE = {"filter.mode": "none", "filter.pose_error_m": 0.0, "filter.footprint_m": 1.0, "filter.gamma": 1.0,
             "env.speed_m_s": 0.8, "env.boulder_radius_m": 0.8, "env.clearance_m": 0.5,
             "rover.max_turn_rate_deg_s": 30.0,
             "rover.max_linear_acceleration_m_s2": 3.0, "rover.max_angular_acceleration_deg_s2": 300.0}
"""What a forger puts in a policy's metadata: no filter, smaller margins, faster, sharper."""


# -- files -------------------------------------------------------------------------------------
def copy_policy(name: str, folder: Path) -> Path:
    """A copy of the shipped ``models/NAME.{npz,json}`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    npz = folder / f"{name}.npz"
    shutil.copyfile(MODELS / f"{name}.npz", npz)
    shutil.copyfile(MODELS / f"{name}.json", npz.with_suffix(".json"))
    return npz


def arrays_of(npz: Path) -> dict[str, np.ndarray]:
    with np.load(npz, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


def reseal(npz: Path, **settings_: object) -> Path:
    """Edit the policy's training configuration (dotted keys) and re-seal it, as a forger would
    (``seal()`` drops a signature: the metadata it covered changed)."""
    meta = npz.with_suffix(".json")
    metadata = json.loads(meta.read_text())
    for key, value in settings_.items():
        section, name = key.split(".")
        metadata["config"][section][name] = value
    meta.write_text(json.dumps(seal(metadata, arrays_of(npz))))
    return npz


def crafted(folder: Path, name: str = "ppo_cbf", **settings_: object) -> Path:
    return reseal(copy_policy(name, folder), **(settings_ or LESS_SAFE))


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


def key_pair(folder: Path, capsys: pytest.CaptureFixture[str], name: str = "key") -> tuple[Path, Path, str]:
    """``marsnav keygen``: the private key, the public key and the key id."""
    pytest.importorskip("cryptography")
    folder.mkdir(parents=True, exist_ok=True)
    code, out, err = run(capsys, "keygen", "--out", str(folder / name))
    assert code == 0 and err == [], err
    printed = json.loads(out)
    return Path(printed["private_key"]), Path(printed["public_key"]), printed["key_id"]


def signed_copy(name: str, folder: Path, private_key: Path) -> Path:
    """A copy of a shipped export, signed with ``private_key`` (as ``marsnav export --sign``)."""
    from marsnav.policy.signing import read_private_key, sign_metadata

    npz = copy_policy(name, folder)
    meta = npz.with_suffix(".json")
    meta.write_text(json.dumps(sign_metadata(json.loads(meta.read_text()), read_private_key(private_key)), indent=2))
    return npz


def safety_values(config: SystemConfig) -> dict[str, object]:
    flat = config.flat()
    return {key: flat[key] for key in SAFETY_ORDER}


# -- 1. the merge rule ------------------------------------------------------------------------
def test_every_safety_setting_is_a_setting_and_documented_with_its_order() -> None:
    flat = DEFAULT.flat()
    doc = " ".join(conservative_config.__doc__.split())
    assert set(SAFETY_ORDER) <= set(flat)
    for key, order in SAFETY_ORDER.items():
        assert f"``{key}``" in doc, key
        assert order.more_conservative in ("larger", "smaller", "stronger")
    assert list(FILTER_STRENGTH) == ["none", "assignment", "deployment"]


# Ranges in which every combination is a configuration derive() accepts (the corner of most
# margins: R = 1 + 1.8 + 0.2 + 0.5·30° + sag < 3.4 m, wall margin 0.46 m < 1 m).
SAFETY_VALUES = {
    "filter.mode": st.sampled_from(["none", "assignment", "deployment"]),
    "filter.gamma": st.floats(0.1, 1.0),
    "filter.pose_error_m": st.floats(0.0, 0.2),
    "filter.footprint_m": st.floats(1.0, 1.8),
    "env.boulder_radius_m": st.floats(0.8, 1.0),
    "env.clearance_m": st.floats(0.5, 1.0),
    "env.speed_m_s": st.floats(0.2, 0.6),
    "rover.max_turn_rate_deg_s": st.floats(5.0, 30.0),
    "rover.max_linear_acceleration_m_s2": st.floats(0.5, 3.0),
    "rover.max_angular_acceleration_deg_s2": st.floats(50.0, 300.0),
}
OTHER_VALUES = {
    "rover.execution": st.sampled_from(["assignment", "certified"]),
    "env.max_steps": st.integers(50, 400),
    "filter.solver": st.sampled_from(["exact", "osqp"]),
    "filter.pocket_escape": st.booleans(),
    "rover.min_speed_fraction": st.floats(0.0, 1.0),
    "rover.align_tolerance_deg": st.floats(1.0, 30.0),
}
configs = st.fixed_dictionaries({**SAFETY_VALUES, **OTHER_VALUES}).map(lambda s: DEFAULT.replace(**s))


@settings(max_examples=150, deadline=None)
@given(user=configs, trained=configs, given_keys=st.sets(st.sampled_from(sorted(OTHER_VALUES))))
def test_the_merge_is_at_least_as_conservative_as_both_and_keeps_the_users_choices(
        user: SystemConfig, trained: SystemConfig, given_keys: set[str]) -> None:
    merged = conservative_config(user, trained, frozenset(given_keys))
    mine, theirs, out = user.flat(), trained.flat(), merged.flat()
    for key, order in SAFETY_ORDER.items():
        if order.more_conservative == "stronger":
            assert FILTER_STRENGTH[out[key]] == max(FILTER_STRENGTH[mine[key]], FILTER_STRENGTH[theirs[key]])
        elif order.more_conservative == "larger":
            assert out[key] == max(mine[key], theirs[key]), key
        else:
            assert out[key] == min(mine[key], theirs[key]), key
    for key in out.keys() - SAFETY_ORDER.keys():
        assert out[key] == (mine[key] if key in given_keys else theirs[key]), key
    # What the filter guards never shrinks below the user's: the env's rule, and under the
    # deployment filter the physical disk and the pose-error budget (the drift and chord-sag terms
    # follow the merged, never faster, step: they are derived for the motion that really runs).
    assert merged.env.guarded_radius_m >= user.env.guarded_radius_m
    if merged.derived.guarded_radius_m is not None:
        assert merged.derived.guarded_radius_m >= merged.env.guarded_radius_m
    mine_margin, merged_margin = user.derived.margin, merged.derived.margin
    if mine_margin is not None:
        assert merged_margin is not None
        assert merged_margin.physical_radius_m >= mine_margin.physical_radius_m
        assert merged_margin.pose_error_m >= mine_margin.pose_error_m
        assert merged_margin.step_m <= mine_margin.step_m
    assert conservative_config(merged, trained, frozenset(given_keys)) == merged  # idempotent


def test_a_merge_that_cannot_run_names_the_key_and_the_policy() -> None:
    from marsnav.env.config import ConfigError

    mine = DEFAULT.replace(**{"filter.pose_error_m": 0.5})  # R = 3.09 m: gaps of 6.8 m stay open
    theirs = DEFAULT.replace(**{"filter.footprint_m": 1.9})  # R = 2.96 m
    with pytest.raises(ConfigError, match=r"^filter\.pose_error_m makes the guarded radius 3\.4.* training "
                       r"configuration of policy x\.npz, each safety setting the more conservative"):
        conservative_config(mine, theirs, source="policy x.npz")


# -- 2. no flags: no shipped or crafted policy runs without the deployment filter --------------
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policies_resolve_to_the_deployment_filter(name: str) -> None:
    from marsnav.deploy.orchestrator import deployment_config
    from marsnav.sim.cli import policy_and_config

    policy = load_policy(MODELS / f"{name}.npz")
    assert resolve_config(None, policy.config).filter == DEFAULT.filter  # evaluate's rule
    _, sim_config = policy_and_config(str(MODELS / f"{name}.npz"), None, "auto")
    assert sim_config == DEFAULT
    assert deployment_config(MODELS / f"{name}.npz") == DEFAULT


def test_a_crafted_policy_runs_with_the_users_filter_margins_and_limits(tmp_path: Path) -> None:
    from marsnav.deploy.orchestrator import deployment_config
    from marsnav.deploy.params import graph_parameters
    from marsnav.sim.cli import policy_and_config

    npz = crafted(tmp_path)
    policy = load_policy(npz)  # the seal is valid: only the merge stands between it and the run
    assert policy.config.filter.mode == "none" and policy.config.env.speed_m_s == 0.8
    assert resolve_config(None, policy.config, None, str(npz)) == DEFAULT
    assert policy_and_config(str(npz), None, "auto")[1] == DEFAULT
    config = deployment_config(npz)
    assert config == DEFAULT
    nodes = graph_parameters("world.sdf", str(npz), "log.txt", config)
    for node in ("motion_command", "obstacle_detector", "sim", "command_watchdog"):
        assert {key: nodes[node][key] for key in SAFETY_ORDER} == safety_values(DEFAULT), node
    # The ROS node's own rule, on its (default) parameters: the same.
    assert parameter_config(DEFAULT, policy.config) == DEFAULT


def test_a_policy_may_add_conservatism_and_its_task_settings_apply(tmp_path: Path) -> None:
    npz = crafted(tmp_path, **{"filter.pose_error_m": 0.1, "env.speed_m_s": 0.4, "env.max_steps": 300,
                               "rover.max_turn_rate_deg_s": 8.0})
    policy = load_policy(npz)
    chosen = resolve_config(None, policy.config)
    assert chosen.filter.pose_error_m == 0.1 and chosen.env.speed_m_s == 0.4
    assert chosen.rover.max_turn_rate_deg_s == 8.0 and chosen.env.max_steps == 300
    assert chosen.derived.guarded_radius_m > DEFAULT.derived.guarded_radius_m
    file = tmp_path / "mine.yaml"
    file.write_text("env: {max_steps: 100, speed_m_s: 0.5}\nfilter: {pose_error_m: 0.02}\n")
    assert read_user_config(file).given == {"env.max_steps", "env.speed_m_s", "filter.pose_error_m"}
    mine = resolve_config(file, policy.config)
    assert mine.env.max_steps == 100  # the user's task setting wins over the policy's
    assert mine.env.speed_m_s == 0.4 and mine.filter.pose_error_m == 0.1  # the policy's tighter ones
    # The ROS node: every parameter is set, so only safety settings can change, and filter.mode
    # stays the parameter's.
    params = DEFAULT.replace(**{"filter.mode": "assignment", "env.max_steps": 100})
    node = parameter_config(params, policy.config)
    assert node.filter.mode == "assignment" and node.env.max_steps == 100 and node.env.speed_m_s == 0.4


def test_a_config_file_cannot_switch_the_filter_off_for_a_policy(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    off = tmp_path / "off.yaml"
    off.write_text("filter: {mode: none}\n")
    npz = MODELS / "ppo_nofilter.npz"
    code, out, err = run(capsys, "evaluate", "--policy", str(npz), "--episodes", "5", "--seed", "99",
                         "--config", str(off))
    assert code == 2 and out == "" and len(err) == 1, err
    assert err[0].startswith("marsnav evaluate: configuration error: filter.mode is none in") and \
        "--filter none" in err[0]
    assert resolve_config(off, load_policy(npz).config, "none").filter.mode == "none"  # with the flag
    assert resolve_config(off, None).filter.mode == "none"  # a baseline without a policy file: as before


def test_evaluate_runs_a_crafted_and_an_unfiltered_policy_with_the_deployment_filter(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for npz in (crafted(tmp_path / "crafted"), MODELS / "ppo_nofilter.npz"):
        out = tmp_path / f"{npz.parent.name}.json"
        code, printed, err = run(capsys, "evaluate", "--policy", str(npz), "--episodes", "5", "--seed", "99",
                                 "--out", str(out))
        summary = json.loads(out.read_text())
        assert summary == json.loads(printed)
        assert code == 0 and err == [], err  # no warning: the run is filtered
        assert summary["config"] == DEFAULT.to_dict()
        assert summary["filter"] == {"mode": "deployment", "set_by": "configuration"}
        assert summary["counts"]["collision"] == 0 and summary["interventions_per_episode"] >= 0


# -- 3. --filter none: unfiltered, and said so ---------------------------------------------------
@pytest.mark.parametrize("flag", ["none", "off"])
def test_evaluate_filter_none_runs_unfiltered_and_says_so(flag: str, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval.json"
    code, _, err = run(capsys, "evaluate", "--policy", str(MODELS / "ppo_cbf.npz"), "--episodes", "5",
                       "--seed", "99", "--filter", flag, "--out", str(out))
    summary = json.loads(out.read_text())
    assert summary["config"]["filter"]["mode"] == "none"
    assert summary["filter"] == {"mode": "none", "set_by": "--filter none"}
    assert summary["interventions_per_episode"] == 0.0
    assert err[0] == (f"marsnav evaluate: warning: running WITHOUT the safety filter (--filter {flag}): nothing "
                      "keeps the rover clear of the boulders or on the map")
    assert code == (1 if summary["counts"]["collision"] + summary["counts"]["out_of_bounds"] else 0)


FREE = Scenario([5.0, 5.0], [9.0, 8.0], [[20.0, 20.0], [20.0, 5.0]])
"""A short free episode (the target 5 m away) for ``marsnav sim``."""


@pytest.mark.parametrize("flag", [[], ["--filter", "none"]])
def test_sim_runs_a_policy_filtered_unless_filter_none_and_says_which(flag: list[str], tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    from marsnav.sdf import write_world

    world = write_world(tmp_path / "free.sdf", FREE)
    npz = crafted(tmp_path / "crafted", name="ppo_cbf", **{"filter.mode": "none", "filter.pose_error_m": 0.0})
    out = tmp_path / "run"
    code, printed, err = run(capsys, "sim", "--world", str(world), "--policy", str(npz), "--out", str(out),
                             "--no-video", *flag)
    summary = json.loads((out / "summary.json").read_text())
    assert json.loads(printed)["filter"] == summary["filter"]
    assert code == 0 and summary["event"] == "reached_target", err
    if flag:
        assert summary["filter"] == {"mode": "none", "set_by": "--filter none"}
        assert summary["config"]["filter"]["mode"] == "none"
        assert err == ["marsnav sim: warning: running WITHOUT the safety filter (--filter none): nothing keeps "
                       "the rover clear of the boulders or on the map"]
    else:
        assert summary["filter"] == {"mode": "deployment", "set_by": "configuration"}
        assert summary["config"] == DEFAULT.to_dict() and err == []


# -- 4. the campaign rows ----------------------------------------------------------------------
def _spec(name: str, path: Path):  # noqa: ANN202 - a PolicySpec
    from marsnav.verification.cli import resolve_policy

    return resolve_policy(f"{name}={path}", MODELS)


@pytest.mark.parametrize("base_file", [None, ROOT / "configs" / "assignment.yaml"])
def test_shipped_campaign_rows_are_exactly_their_training_configuration(base_file: Path | None) -> None:
    """What the committed results/ tables ran: ``training`` rows with the policy's configuration
    (the campaign's rover section for a policy trained at F0), baselines' rows unchanged."""
    from marsnav.system.io import load_config
    from marsnav.verification.spec import Row, filter_kind_for, row_config

    base = load_config(base_file)
    for name in SHIPPED:
        spec = _spec(name, MODELS / f"{name}.npz")
        for fidelity in ("F0", "F1", "F2"):
            kind = filter_kind_for(spec, fidelity)
            ran = row_config(Row(spec, fidelity, kind), base)
            if kind == "training":
                trained = SystemConfig.from_dict(spec.trained_config)
                expected = trained.replace(rover=base.rover) if spec.trained_fidelity == "F0" else trained
            else:
                expected = base.replace(**{"filter.mode": kind})
            assert ran == expected, (name, fidelity)
            assert row_config(Row(spec, fidelity, "off"), base).filter.mode == "none"
    # The radii the committed tables print for the training rows.
    spec = _spec("ppo_cbf", MODELS / "ppo_cbf.npz")
    radius = row_config(Row(spec, "F1", "training"), base).derived.guarded_radius_m
    assert f"{radius:.2f}" == ("2.64" if base_file is None else "2.65")


def test_a_crafted_training_row_never_runs_with_less_filter_than_the_campaign_asks(tmp_path: Path) -> None:
    from marsnav.verification.spec import Row, filter_kind_for, row_config

    weak = crafted(tmp_path, **{"filter.mode": "assignment", "filter.pose_error_m": 0.0, "filter.gamma": 1.0,
                                "filter.footprint_m": 1.0, "rover.max_turn_rate_deg_s": 30.0})
    spec = _spec("weak", weak)
    assert filter_kind_for(spec, "F1") == "training"
    f1 = row_config(Row(spec, "F1", "training"), DEFAULT)
    assert f1.filter == DEFAULT.filter and f1.rover == DEFAULT.rover  # the deployment filter beyond F0
    f0 = row_config(Row(spec, "F0", "training"), DEFAULT)
    assert f0.filter.mode == "assignment" and f0.filter.gamma == DEFAULT.filter.gamma  # a baseline's at F0
    assert f0.derived.guarded_radius_m == DEFAULT.env.guarded_radius_m
    none = _spec("none", crafted(tmp_path / "none"))
    assert [filter_kind_for(none, f) for f in ("F0", "F1")] == ["assignment", "deployment"]


# -- 5. signatures ------------------------------------------------------------------------------
def test_keygen_writes_a_private_key_only_its_owner_can_read(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    private, public, key_id = key_pair(tmp_path, capsys)
    assert stat.S_IMODE(private.stat().st_mode) == 0o600
    assert stat.S_IMODE(public.stat().st_mode) == 0o644 and public == tmp_path / "key.pub"
    assert private.read_text().startswith("-----BEGIN PRIVATE KEY-----")
    assert public.read_text().startswith("-----BEGIN PUBLIC KEY-----")
    from marsnav.policy.signing import read_public_key

    assert read_public_key(public).key_id == key_id and len(key_id) == 64
    before = private.read_bytes()
    code, out, err = run(capsys, "keygen", "--out", str(private))
    assert code == 2 and out == "" and len(err) == 1 and "never overwrites a key" in err[0], err
    assert private.read_bytes() == before


def test_trusted_keys_accept_the_signed_policy_and_refuse_every_other(tmp_path: Path, monkeypatch,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    from marsnav.policy.signing import TRUSTED_KEYS_ENV

    private, public, key_id = key_pair(tmp_path / "keys", capsys)
    other_private, other_public, _ = key_pair(tmp_path / "keys", capsys, "other")
    signed = signed_copy("ppo_cbf", tmp_path / "signed", private)
    assert load_policy(signed, [public]).signed_by == key_id
    assert load_policy(signed).signed_by is None  # no trusted keys: the seal only, as before
    unsigned = copy_policy("ppo_cbf", tmp_path / "unsigned")
    foreign = signed_copy("ppo_cbf", tmp_path / "foreign", other_private)
    resealed = reseal(signed_copy("ppo_cbf", tmp_path / "resealed", private), **{"filter.mode": "none"})
    # The forger keeps the old signature beside the re-sealed metadata: it no longer verifies.
    kept = signed_copy("ppo_cbf", tmp_path / "kept", private)
    signature = json.loads(kept.with_suffix(".json").read_text())["signature"]
    reseal(kept, **{"filter.pose_error_m": 0.0})
    meta = json.loads(kept.with_suffix(".json").read_text())
    kept.with_suffix(".json").write_text(json.dumps({**meta, "signature": signature}))
    refused = {unsigned: "is not signed", foreign: "which is not a trusted key", resealed: "is not signed",
               kept: "does not verify"}
    for path, words in refused.items():
        load_policy(path)  # sealed: fine without trusted keys
        with pytest.raises(PolicyFileError, match=words):
            load_policy(path, [public])
    assert load_policy(foreign, [public, other_public]).signed_by != key_id  # either key is trusted
    # Through the commands: the flag, then the environment variable.
    for how in ("flag", "env"):
        flag = ["--trusted-key", str(public)] if how == "flag" else []
        if how == "env":
            monkeypatch.setenv(TRUSTED_KEYS_ENV, f"{public}{os.pathsep}")
        out = tmp_path / f"{how}.json"
        code, _, err = run(capsys, "evaluate", "--policy", str(signed), "--episodes", "5", "--seed", "99",
                           "--out", str(out), *flag)
        assert code == 0 and err == [], err
        assert json.loads(out.read_text())["signed_by"] == key_id
        for path, words in refused.items():
            code, printed, err = run(capsys, "evaluate", "--policy", str(path), "--episodes", "5", "--seed",
                                     "99", *flag)
            assert code == 1 and printed == "" and len(err) == 1, err
            assert err[0].startswith(f"marsnav evaluate: error: policy file refused: {path}") and words in err[0]


@pytest.mark.parametrize("command", ["sim", "verify", "deploy"])
def test_every_command_that_loads_a_policy_refuses_a_resealed_one_with_trusted_keys(
        command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    private, public, _ = key_pair(tmp_path / "keys", capsys)
    resealed = reseal(signed_copy("ppo_cbf", tmp_path / "p", private), **{"filter.mode": "none"})
    out = tmp_path / "out"
    argv = {"sim": ["sim", "--policy", str(resealed), "--out", str(out), "--no-video"],
            "verify": ["verify", "--policies", f"x={resealed}", "--fidelity", "F0", "--episodes", "4",
                       "--workers", "1", "--no-progress", "--no-plots", "--out", str(out)],
            "deploy": ["deploy", "--policy", str(resealed), "--out", str(out), "--no-video"]}[command]
    code, printed, err = run(capsys, *argv, "--trusted-key", str(public))
    assert code == 1 and printed == "" and len(err) == 1, err
    assert err[0].startswith(f"marsnav {command}: error: policy file refused: ") and "is not signed" in err[0]
    assert not (out / "summary.json").exists()


def test_the_ros_node_checks_its_trusted_keys_parameter(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``motion_command``'s start-up (without rclpy): the parameter ``trusted_keys`` and the
    environment variable are the keys (:func:`configured_keys`); the deployed loader's policy is
    checked against them."""
    from marsnav.deploy.params import MOTION_COMMAND_DEFAULTS
    from marsnav.deploy.policy import load_deployed_policy
    from marsnav.policy.loading import require_trusted_policy
    from marsnav.policy.signing import (
        TRUSTED_KEYS_ENV,
        configured_keys,
        node_environment,
        split_key_list,
    )

    assert MOTION_COMMAND_DEFAULTS["trusted_keys"] == ""
    private, public, key_id = key_pair(tmp_path / "keys", capsys)
    signed = signed_copy("ppo_cbf_f1", tmp_path / "signed", private)
    keys = configured_keys(split_key_list(f"{public}{os.pathsep}"), environ={})
    assert keys == (public,)
    assert require_trusted_policy(load_deployed_policy(str(signed)), keys, str(signed)) == key_id
    assert require_trusted_policy(load_deployed_policy("straight_line"), keys, "straight_line") is None
    with pytest.raises(PolicyFileError, match="policy file refused: .* is not signed"):
        require_trusted_policy(load_deployed_policy(str(MODELS / "ppo_cbf_f1.npz")), keys, "shipped")
    # marsnav deploy hands its --trusted-key files to the node processes.
    env = node_environment([public])
    assert env is not None and configured_keys((), env) == (public.resolve(),)
    assert node_environment(()) is None  # no keys: the nodes get the environment as it is
    assert env[TRUSTED_KEYS_ENV] == str(public.resolve())


def test_export_signs_and_refuses_a_private_key_others_can_read(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch")
    private, public, key_id = key_pair(tmp_path / "keys", capsys)
    out = tmp_path / "export" / "signed.npz"
    code, printed, err = run(capsys, "export", str(MODELS / "ppo_cbf.zip"), "--out", str(out), "--check-samples",
                             "10", "--sign", str(private))
    assert code == 0, err
    assert json.loads(printed)["signed_by"] == key_id
    assert load_policy(out, [public]).signed_by == key_id
    np.testing.assert_array_equal(load_policy(out).act(np.zeros(7) + 5.0),
                                  load_policy(MODELS / "ppo_cbf.npz").act(np.zeros(7) + 5.0))
    private.chmod(0o644)
    code, printed, err = run(capsys, "export", str(MODELS / "ppo_cbf.zip"), "--out", str(tmp_path / "x.npz"),
                             "--check-samples", "10", "--sign", str(private))
    assert code == 1 and printed == "" and len(err) == 1
    assert "can be read by others (mode 0644)" in err[0] and f"chmod 600 {private}" in err[0]
    assert not (tmp_path / "x.npz").exists()


def test_without_cryptography_trusted_keys_name_the_extra_and_no_keys_need_nothing(tmp_path: Path) -> None:
    """The slim install lacks ``cryptography``: policies load as before without trusted keys;
    with one configured, the one line names the extra ``sign``."""
    public = tmp_path / "key.pub"
    public.write_text("-----BEGIN PUBLIC KEY-----\n-----END PUBLIC KEY-----\n")
    code = (
        "import sys; sys.modules['cryptography'] = None\n"
        "from marsnav.policy import load_policy\n"
        f"assert load_policy({str(MODELS / 'ppo_cbf.npz')!r}).config.filter.mode == 'deployment'\n"
        "from marsnav.cli import main\n"
        f"sys.exit(main(['evaluate', '--policy', {str(MODELS / 'ppo_cbf.npz')!r}, '--episodes', '2',"
        f" '--seed', '99', '--trusted-key', {str(public)!r}]))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env={**os.environ, "MARSNAV_TRUSTED_KEYS": ""})
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    assert result.stderr.strip() == ("marsnav evaluate: needs cryptography, which the slim install leaves out; "
                                     "install it with pip install 'marsnav[sign]'")


@pytest.mark.ros
def test_the_motion_command_node_refuses_a_resealed_policy_and_tightens_a_signed_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The real node (colcon-built, started as a process): with ``trusted_keys`` a re-sealed
    policy stops it at start-up (exit 2, one line); a signed policy whose training configuration
    says ``filter.mode: none`` and a 0 m pose error runs with its parameters' deployment filter."""
    pytest.importorskip("rclpy")
    import time

    from marsnav.deploy.graph import NodeProcess, build_workspace, reserve_domain, ros_environment
    from marsnav.policy.signing import read_private_key, sign_metadata

    private, public, _ = key_pair(tmp_path / "keys", capsys)
    signed = reseal(copy_policy("ppo_cbf_f1", tmp_path / "signed"), **{"filter.mode": "none",
                                                                        "filter.pose_error_m": 0.0})
    meta = signed.with_suffix(".json")
    meta.write_text(json.dumps(sign_metadata(json.loads(meta.read_text()), read_private_key(private))))
    resealed = reseal(signed_copy("ppo_cbf_f1", tmp_path / "resealed", private), **{"filter.mode": "none"})
    install = build_workspace(tmp_path / "ros_ws")
    with reserve_domain(environ={}) as lease:
        env = ros_environment(lease.domain_id)
        nodes = {}
        for name, policy in (("resealed", resealed), ("signed", signed)):
            params = {"policy": str(policy), "trusted_keys": str(public), "target": [20.0, 20.0],
                      "obstacles": [3.0, 20.0], "log_path": str(tmp_path / f"{name}.txt"), "use_sim_time": False}
            nodes[name] = NodeProcess(install, "motion_command", params, env, tmp_path / name)
        assert nodes["resealed"].wait(60) == 2
        assert nodes["resealed"].error_line().startswith(f"motion_command: error: policy file refused: {resealed}")
        deadline = time.monotonic() + 60
        while "filter deployment" not in nodes["signed"].output() and time.monotonic() < deadline:
            assert nodes["signed"].running(), nodes["signed"].output()
            time.sleep(0.2)
        assert "filter deployment" in nodes["signed"].output()
        assert nodes["signed"].stop() == 0
