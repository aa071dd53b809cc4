"""Hostile policy files: no code from data, integrity, one clear line from every command.

The files are built from the shipped ``models/ppo_cbf.zip`` and its export (real SB3 and marsnav
files), then tampered with: a pickled ``os.system("touch SENTINEL")`` reducer planted in the
zip's ``data`` member (SB3's pickled ``policy_class``) and in ``policy.pth``, metadata edited,
arrays reshaped. Every probe runs the real command (``marsnav sim | evaluate | verify | export``)
and checks what the user sees: the exit code, the one line on stderr, the files written, and that
the sentinel never appears. A positive control shows the payload is live: SB3's own loader runs it.
"""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marsnav.cli import main
from marsnav.policy.loading import PolicyFileError, load_policy, seal

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
SHIPPED_ZIP = MODELS / "ppo_cbf.zip"
SHIPPED_NPZ = MODELS / "ppo_cbf.npz"
pytestmark = pytest.mark.skipif(not SHIPPED_ZIP.is_file() or not SHIPPED_NPZ.is_file(),
                                reason="needs the shipped models/ppo_cbf.{zip,npz,json}")


class _Payload:
    """Unpickling this runs ``os.system(command)``: what a hostile model file carries."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):  # noqa: ANN204 - pickle protocol
        return (os.system, (self.command,))


def payload(sentinel: Path) -> bytes:
    """Pickle bytes that create ``sentinel`` when unpickled (protocol 2, as torch writes)."""
    return pickle.dumps(_Payload(f"touch {sentinel}"), protocol=2)


def torch_file_with(pickled: bytes) -> bytes:
    """A real ``torch.save`` archive whose ``data.pkl`` is replaced by ``pickled``."""
    torch = pytest.importorskip("torch")
    buffer = io.BytesIO()
    torch.save({"w": torch.zeros(2)}, buffer)
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(buffer.getvalue())) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            dst.writestr(name, pickled if name.endswith("data.pkl") else src.read(name))
    return out.getvalue()


def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def write_zip(path: Path, contents: dict[str, bytes | None]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in contents.items():
            if data is not None:
                archive.writestr(name, data)
    return path


def evil_data(original: bytes, sentinel: Path) -> bytes:
    """SB3's ``data`` JSON with its pickled ``policy_class`` replaced by the payload."""
    data = json.loads(original)
    data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>",
                            ":serialized:": base64.b64encode(payload(sentinel)).decode("ascii")}
    return json.dumps(data).encode("utf-8")


EVIL_KINDS = ("sb3_only", "pth_pickle", "pth_torch")
"""``sb3_only``: payloads in ``data`` and ``policy.pth``, no marsnav metadata (a plain SB3 file);
``pth_pickle`` / ``pth_torch``: the marsnav metadata kept, ``policy.pth`` a bare pickle / a real
torch archive carrying the payload, and the payload in ``data`` as well."""


def make_evil(kind: str, folder: Path, sentinel: Path) -> Path:
    original = members(SHIPPED_ZIP)
    contents: dict[str, bytes | None] = dict(original)
    contents["data"] = evil_data(original["data"], sentinel)
    if kind == "sb3_only":
        contents["marsnav_policy.json"] = None
        contents["policy.pth"] = torch_file_with(payload(sentinel))
    elif kind == "pth_pickle":
        contents["policy.pth"] = payload(sentinel)
    elif kind == "pth_torch":
        contents["policy.pth"] = torch_file_with(payload(sentinel))
    else:
        raise ValueError(kind)
    return write_zip(folder / f"evil_{kind}.zip", contents)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    """``marsnav ARGV`` in-process: exit code, stdout, stderr lines."""
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


def command_line(command: str, policy: Path, out: Path) -> list[str]:
    """The command under test, pointed at ``policy``, writing under ``out``."""
    if command == "sim":
        return ["sim", "--policy", str(policy), "--out", str(out), "--no-video"]
    if command == "evaluate":
        return ["evaluate", "--policy", str(policy), "--episodes", "4", "--seed", "99",
                "--out", str(out / "eval.json")]
    if command == "verify":
        return ["verify", "--policies", f"evil={policy}", "--fidelity", "F0", "--episodes", "4",
                "--shard-size", "2", "--workers", "1", "--no-progress", "--no-plots", "--out", str(out)]
    if command == "export":
        return ["export", str(policy), "--out", str(out / "exported.npz"), "--check-samples", "10"]
    raise ValueError(command)


COMMANDS = ("sim", "evaluate", "verify", "export")


# -- 1. no code from data ----------------------------------------------------------------------
def test_the_payload_is_live_when_sb3_loads_the_file(tmp_path: Path) -> None:
    """Positive control: SB3's own ``PPO.load`` runs the planted ``policy_class`` (so the files
    below are really hostile, and their sentinel would appear if marsnav unpickled them)."""
    sb3 = pytest.importorskip("stable_baselines3")
    sentinel = tmp_path / "SENTINEL"
    evil = make_evil("pth_torch", tmp_path, sentinel)
    with pytest.raises(Exception):  # noqa: B017 - whatever SB3 fails with after running the payload
        sb3.PPO.load(evil, device="cpu")
    assert sentinel.exists()


@pytest.mark.parametrize("kind", EVIL_KINDS)
@pytest.mark.parametrize("command", COMMANDS)
def test_a_hostile_zip_runs_no_code_and_is_refused_in_one_line(command: str, kind: str, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    sentinel = tmp_path / "SENTINEL"
    evil = make_evil(kind, tmp_path, sentinel)
    out = tmp_path / "out"
    code, stdout, err = run(capsys, *command_line(command, evil, out))
    assert not sentinel.exists(), "code from the file ran"
    assert code == 1
    assert stdout == ""
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith(f"marsnav {command}: error: {evil}")
    assert "marsnav export" in line and "trusted" in line
    assert "weights_only=False" not in line  # torch's advice would run the file's code
    if kind == "sb3_only":
        assert "no marsnav_policy.json" in line
    else:
        assert "policy.pth is not plain tensors" in line
    written = sorted(p.relative_to(tmp_path).as_posix() for p in out.rglob("*")) if out.exists() else []
    assert written == [], written  # nothing driven, nothing summarised, nothing exported


def test_a_planted_data_member_is_never_read(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The payload in ``data`` alone, the rest authentic: marsnav never reads ``data``, so the
    verified weights run (the same numbers as the shipped zip) and nothing from the file does."""
    sentinel = tmp_path / "SENTINEL"
    original = members(SHIPPED_ZIP)
    tampered = write_zip(tmp_path / "data_only.zip", {**original, "data": evil_data(original["data"], sentinel)})
    results = []
    for policy in (tampered, SHIPPED_ZIP):
        out = tmp_path / policy.stem
        code, _, err = run(capsys, *command_line("evaluate", policy, out))
        assert code == 0, err
        results.append({k: v for k, v in json.loads((out / "eval.json").read_text()).items()
                        if k not in ("policy", "wall_time_s")})
    assert results[0] == results[1]
    assert not sentinel.exists()


def test_garbage_and_truncated_zips_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = {
        "garbage.zip": b"PK\x03\x04 definitely not an archive",
        "empty.zip": b"",
        "truncated.zip": SHIPPED_ZIP.read_bytes()[: SHIPPED_ZIP.stat().st_size // 2],
    }
    original = members(SHIPPED_ZIP)
    metadata_list = write_zip(tmp_path / "list.zip", {**original, "marsnav_policy.json": b"[1, 2]"})
    not_json = write_zip(tmp_path / "notjson.zip", {**original, "marsnav_policy.json": b"\xff\xfe{"})
    no_pth = write_zip(tmp_path / "nopth.zip", {**original, "policy.pth": None})
    torch = pytest.importorskip("torch")
    buffer = io.BytesIO()
    torch.save([torch.zeros(2)], buffer)
    a_list = write_zip(tmp_path / "listpth.zip", {**original, "policy.pth": buffer.getvalue()})
    paths = [tmp_path / name for name in cases] + [metadata_list, not_json, no_pth, a_list]
    for (name, data) in cases.items():
        (tmp_path / name).write_bytes(data)
    for path in paths:
        code, _, err = run(capsys, "evaluate", "--policy", str(path), "--episodes", "2", "--seed", "99")
        assert code == 1 and len(err) == 1, (path.name, err)
        assert err[0].startswith(f"marsnav evaluate: error: {path}"), err


def test_a_copied_marsnav_metadata_cannot_vouch_for_other_weights(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Another policy's genuine tensors under ppo_cbf's metadata: the weights hash refuses them."""
    original = members(SHIPPED_ZIP)
    other = members(MODELS / "ppo_nofilter.zip") if (MODELS / "ppo_nofilter.zip").is_file() else None
    if other is None:
        pytest.skip("needs models/ppo_nofilter.zip")
    mixed = write_zip(tmp_path / "mixed.zip", {**original, "policy.pth": other["policy.pth"]})
    code, _, err = run(capsys, "evaluate", "--policy", str(mixed), "--episodes", "2", "--seed", "99")
    assert code == 1 and len(err) == 1
    assert "weights do not match" in err[0]


# -- 2. integrity, through the commands ----------------------------------------------------------
def export_copy(folder: Path) -> tuple[Path, Path]:
    """A copy of the shipped export (.npz and .json) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    npz, meta = folder / "policy.npz", folder / "policy.json"
    shutil.copyfile(SHIPPED_NPZ, npz)
    shutil.copyfile(SHIPPED_NPZ.with_suffix(".json"), meta)
    return npz, meta


def edit_json(path: Path, edit) -> None:  # noqa: ANN001 - a callable on the metadata dict
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data, indent=2))


@pytest.mark.parametrize("key", ["filter.pose_error_m", "env.clearance_m"])
@pytest.mark.parametrize("command", ["sim", "evaluate", "verify"])
def test_an_edited_configuration_is_refused_naming_the_section(key: str, command: str, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    npz, meta = export_copy(tmp_path / "policy")
    section, name = key.split(".")
    edit_json(meta, lambda data: data["config"][section].__setitem__(name, 0.0))
    out = tmp_path / "out"
    code, _, err = run(capsys, *command_line(command, npz, out))
    assert code == 1 and len(err) == 1, err
    assert f"{meta}: the 'config' section was changed after export" in err[0]
    assert not (out / "summary.json").exists() and not (out / "eval.json").exists()


def test_unknown_metadata_keys_are_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    npz, meta = export_copy(tmp_path / "policy")
    edit_json(meta, lambda data: data.__setitem__("post_install_hook", "rm -rf /"))
    code, _, err = run(capsys, *command_line("evaluate", npz, tmp_path / "out"))
    assert code == 1 and len(err) == 1
    assert "unknown key 'post_install_hook'" in err[0]


def _rewrite_npz(npz: Path, meta: Path, change, reseal: bool) -> None:  # noqa: ANN001
    with np.load(npz, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    change(arrays)
    np.savez(npz, **arrays)
    if reseal:  # a forger who also recomputes the integrity record: the shapes still refuse it
        metadata = json.loads(meta.read_text())
        meta.write_text(json.dumps(seal(metadata, arrays)))


def test_a_wrong_action_bound_shape_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    npz, meta = export_copy(tmp_path / "policy")
    _rewrite_npz(npz, meta, lambda a: a.__setitem__("action_low", np.full(3, -1.0, np.float32)), reseal=False)
    code, _, err = run(capsys, *command_line("evaluate", npz, tmp_path / "out"))
    assert code == 1 and len(err) == 1 and "weights do not match the SHA-256" in err[0]
    _rewrite_npz(npz, meta, lambda a: None, reseal=True)
    code, _, err = run(capsys, *command_line("evaluate", npz, tmp_path / "out"))
    assert code == 1 and len(err) == 1
    assert "action bounds (3,)" in err[0] and str(npz) in err[0]


def test_an_edited_zip_metadata_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    original = members(SHIPPED_ZIP)
    metadata = json.loads(original["marsnav_policy.json"])
    metadata["config"]["filter"]["pose_error_m"] = 0.0
    edited = write_zip(tmp_path / "edited.zip", {**original, "marsnav_policy.json": json.dumps(metadata).encode()})
    code, _, err = run(capsys, *command_line("export", edited, tmp_path / "out"))
    assert code == 1 and len(err) == 1
    assert "the 'config' section was changed after export" in err[0]
    assert not (tmp_path / "out" / "exported.npz").exists()


# -- hostile metadata that a forger re-sealed: never anything but a PolicyFileError ---------------
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6)


def _forged(folder: Path, form: str, section: str, value) -> Path:  # noqa: ANN001 - any JSON value
    """The shipped policy in ``form`` (``npz`` or ``zip``) with ``section`` set to ``value`` and
    the integrity record recomputed, as a forger would."""
    from marsnav.policy.loading import actor_arrays, read_zip_state

    if form == "npz":
        npz, meta = export_copy(folder)
        metadata = json.loads(meta.read_text())
        with np.load(npz, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    else:
        original = members(SHIPPED_ZIP)
        metadata = json.loads(original["marsnav_policy.json"])
        arrays = actor_arrays(read_zip_state(SHIPPED_ZIP), metadata, "shipped")
    metadata[section] = value
    sealed = json.dumps(seal({k: v for k, v in metadata.items() if k != "integrity"}, arrays))
    if form == "npz":
        meta.write_text(sealed)
        return npz
    return write_zip(folder / "forged.zip", {**original, "marsnav_policy.json": sealed.encode()})


@settings(max_examples=40)
@given(form=st.sampled_from(["npz", "zip"]),
       section=st.sampled_from(["observation", "observation_scaling", "architecture",
                                "action_postprocessing", "config", "training", "name", "format"]),
       value=json_values)
def test_resealed_metadata_with_any_section_value_loads_or_is_refused(tmp_path_factory, form, section,
                                                                      value) -> None:
    path = _forged(tmp_path_factory.mktemp("forged"), form, section, value)
    try:
        policy = load_policy(path)
    except PolicyFileError as error:
        assert "\n" not in str(error)
        return
    obs = np.array([3.0, 4.0, 20.0, 20.0, 5.0, 1.0, 0.0, 1.0, 0.0][: len(policy.observation_names)])
    action = policy.act(obs)
    assert action.shape == (2,) and np.all(np.isfinite(action))


@pytest.mark.parametrize("case, words", [
    ("without_settings", "the metadata lacks the key 'training.settings'"),
    ("not_an_object", "the metadata's 'training' section must be an object"),
    ("other_network", "the metadata's 'training.settings' describe another network than policy.pth holds"),
])
def test_export_refuses_resealed_training_settings_it_cannot_rebuild_from(case: str, words: str, tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A forger's re-sealed metadata passes the integrity check, so the export's own reading of
    ``training.settings`` (SB3's policy is rebuilt from them to check the export) must refuse it
    in one line naming the key, writing nothing."""
    shipped = json.loads(members(SHIPPED_ZIP)["marsnav_policy.json"])["training"]
    value = {"without_settings": {k: v for k, v in shipped.items() if k != "settings"},
             "not_an_object": "trained",
             "other_network": {**shipped, "settings": {**shipped["settings"], "net_arch": [7, 7]}}}[case]
    forged = _forged(tmp_path, "zip", "training", value)
    load_policy(forged)  # the integrity record is valid: only the export's reading can refuse it
    code, out, err = run(capsys, *command_line("export", forged, tmp_path / "out"))
    assert code == 1 and out == "" and len(err) == 1, err
    assert err[0].startswith(f"marsnav export: error: {forged}: ") and words in err[0], err
    assert not (tmp_path / "out" / "exported.npz").exists()


def test_an_archive_that_would_unpack_to_gigabytes_is_refused_unread(tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A zip bomb: a member declaring more than any policy holds is refused from its header."""
    from marsnav.policy.loading import MAX_MEMBER_BYTES

    zeros = bytes(MAX_MEMBER_BYTES + 1)
    original = members(SHIPPED_ZIP)
    bombs = [tmp_path / "bomb.zip", tmp_path / "bomb.npz"]
    with zipfile.ZipFile(bombs[0], "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in original.items():
            archive.writestr(name, zeros if name == "policy.pth" else data)
    npz, meta = export_copy(tmp_path / "policy")
    with zipfile.ZipFile(npz, "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("padding.npy", zeros)
    bombs[1] = npz
    for bomb in bombs:
        assert bomb.stat().st_size < MAX_MEMBER_BYTES // 100
        code, _, err = run(capsys, "evaluate", "--policy", str(bomb), "--episodes", "2", "--seed", "99")
        assert code == 1 and len(err) == 1
        assert "would unpack to 64 MiB" in err[0] and "not a marsnav policy" in err[0], err
