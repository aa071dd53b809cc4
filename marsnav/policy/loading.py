"""Load a trained policy, never running code from the file: the exported ``.npz`` or an SB3 ``.zip``.

``load_policy(path).act(obs)`` maps observations of the policy's layout (``observation_names``:
``[x, y, xT, yT, d, dx, dy]``, or with ``cos ψ, sin ψ``; shape ``(d,)`` or ``(N, d)``) to actions
(shape ``(2,)`` or ``(N, 2)``): the deterministic action of the trained PPO policy, exactly what
SB3's ``predict(obs, deterministic=True)`` returns (the Gaussian mean clipped to the action box).
The control stack normalises it to a unit direction. ``.config`` is the system configuration the
policy was trained with.

Both forms become the same numpy network (:class:`NumpyMLPPolicy`):

* ``.npz`` + ``.json`` (``marsnav export``): arrays read with ``allow_pickle=False``;
* SB3 ``.zip`` (``marsnav train``'s ``model.save``): only its ``policy.pth``, read as plain
  tensors with ``torch.load(weights_only=True)``, and the project's own metadata
  ``marsnav_policy.json``; SB3's ``data`` member, whose pickled classes can run arbitrary code
  when SB3 loads the file, is never read. A ``.zip`` without that metadata is refused.

**Integrity, not authorship.** The metadata records the SHA-256 of the weights and of each of
its own sections (``integrity``): weights or a section changed after export (say the filter's
settings) are refused, naming what changed; a key the format does not know is refused by name.
The seal is unkeyed: it proves that the file is not corrupt and was not edited *without
re-sealing*, not who made it, since anyone can edit the metadata and run :func:`seal` again. So a
policy's metadata is never trusted to lower a run's safety (its training configuration may only
make the user's more conservative, :mod:`marsnav.system.safety_settings`), and authorship is what
an Ed25519 signature proves (:mod:`marsnav.policy.signing`): with trusted keys
(``load_policy(path, trusted_keys)``, ``--trusted-key``, ``MARSNAV_TRUSTED_KEYS``) a policy must
carry a valid signature by one of them.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.env.observation import ASSIGNMENT_OBSERVATION, layout_name
from marsnav.policy.file_format import INTEGRITY, SIGNATURE, PolicyFileError
from marsnav.policy.preprocessing import features
from marsnav.policy.signing import require_trusted
from marsnav.system.config import SystemConfig

METADATA_FORMAT = "marsnav-policy/2"
ZIP_METADATA_MEMBER = "marsnav_policy.json"
"""Name of the metadata file ``marsnav train`` writes inside the SB3 ``.zip``."""
REQUIRED_KEYS = frozenset({"format", "name", "observation", "observation_scaling", "architecture",
                           "action_postprocessing", "config", "training", INTEGRITY})
OPTIONAL_KEYS = frozenset({"algorithm", "source_model", "weights_file", "export_check", SIGNATURE})
UNSEALED = frozenset({INTEGRITY, SIGNATURE})
"""The keys the integrity record does not cover: itself, and the signature made over it."""
SIGNATURE_FIELDS = frozenset({"scheme", "key_id", "value"})
"""The fields of a ``signature`` (:mod:`marsnav.policy.signing`)."""


MAX_MEMBER_BYTES = 64 * 2**20
"""Largest uncompressed member of a policy archive read (a marsnav policy's are well under 1 MB):
a hostile archive can declare gigabytes that compress to kilobytes."""


def _member(archive: zipfile.ZipFile, name: str, where: str | Path) -> bytes:
    """``archive``'s member ``name``, refusing one that would unpack to more than
    :data:`MAX_MEMBER_BYTES` (``KeyError`` when absent)."""
    size = archive.getinfo(name).file_size
    if size > MAX_MEMBER_BYTES:
        raise PolicyFileError(f"{where}: {name} would unpack to {size / 2**20:.0f} MiB, more than any "
                              f"policy ({MAX_MEMBER_BYTES // 2**20} MiB); it is not a marsnav policy")
    return archive.read(name)


TRUSTED_ZIP_ADVICE = ("use a .zip written by `marsnav train`, or run `marsnav export` on a trusted "
                      "one and use the .npz it writes")
"""What a refused ``.zip``'s message tells the user to do."""


def weights_sha256(arrays: dict[str, NDArray[Any]]) -> str:
    """SHA-256 over the arrays in name order: name, dtype, shape and raw bytes of each.

    Hashing the arrays (not the file) makes the digest independent of zip timestamps and
    compression, so the same weights always have the same hash.
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(name.encode("utf-8") + b"\0")
        digest.update(array.dtype.str.encode("ascii") + b"\0")
        digest.update(repr(tuple(array.shape)).encode("ascii") + b"\0")
        digest.update(array.tobytes())
    return digest.hexdigest()


def section_sha256(value: Any) -> str:
    """SHA-256 of a metadata section's canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def seal(metadata: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> dict[str, Any]:
    """``metadata`` with its ``integrity`` record: the weights' and every section's SHA-256.

    Anyone can call this after editing a file, so a seal detects corruption and edits made
    without re-sealing, never authorship; re-sealing drops a signature (it no longer covers the
    metadata), and a policy is then refused wherever trusted keys are configured."""
    body = {k: v for k, v in metadata.items() if k not in UNSEALED}
    return {**body, INTEGRITY: {"weights_sha256": weights_sha256(arrays),
                                "sections_sha256": {k: section_sha256(v) for k, v in sorted(body.items())}}}


def policy_sha256(metadata: dict[str, Any]) -> str:
    """One digest for the whole policy (weights and metadata): what campaigns record."""
    return section_sha256(metadata[INTEGRITY])


def check_format(metadata: Any, where: str) -> None:
    """:class:`PolicyFileError` unless ``metadata`` is a JSON object of this format (checked
    before any other part of a file is read)."""
    if not isinstance(metadata, dict) or metadata.get("format") != METADATA_FORMAT:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise PolicyFileError(f"{where} is not marsnav policy metadata (format {found!r}, expected "
                              f"{METADATA_FORMAT!r}); export the policy again with `marsnav export`")


def check_metadata(metadata: Any, arrays: dict[str, NDArray[Any]], where: str,
                   weights_where: str | None = None) -> dict[str, Any]:
    """``metadata`` (from ``where``) if it is this format's, knows every key and matches its
    integrity record and ``arrays`` (from ``weights_where``); :class:`PolicyFileError` naming
    the first problem otherwise."""
    check_format(metadata, where)
    unknown = sorted(set(metadata) - REQUIRED_KEYS - OPTIONAL_KEYS)
    if unknown:
        raise PolicyFileError(f"{where}: unknown key {unknown[0]!r}; policy metadata has "
                              f"{', '.join(sorted(REQUIRED_KEYS | OPTIONAL_KEYS))}")
    missing = sorted(REQUIRED_KEYS - set(metadata))
    if missing:
        raise PolicyFileError(f"{where}: missing key {missing[0]!r}; export the policy again")
    record = metadata[INTEGRITY]
    if not isinstance(record, dict) or not isinstance(record.get("sections_sha256"), dict):
        raise PolicyFileError(f"{where}: the integrity record is malformed; export the policy again")
    if record.get("weights_sha256") != weights_sha256(arrays):
        raise PolicyFileError(f"{weights_where or where}: the weights do not match the SHA-256 recorded "
                              f"in {where}: they were modified or belong to another export; export the "
                              "policy again")
    recorded = record["sections_sha256"]
    for key in sorted(set(metadata) - UNSEALED):
        if recorded.get(key) != section_sha256(metadata[key]):
            raise PolicyFileError(f"{where}: the {key!r} section was changed after export (its SHA-256 "
                                  "does not match the recorded one: the file is corrupt or was edited); a "
                                  "policy is used only as it was trained: export it again rather than "
                                  "editing the metadata")
    stale = sorted(set(recorded) - set(metadata))
    if stale:
        raise PolicyFileError(f"{where}: the {stale[0]!r} section recorded at export is missing")
    signature = metadata.get(SIGNATURE)
    if signature is not None and not (isinstance(signature, dict) and set(signature) == SIGNATURE_FIELDS
                                      and all(isinstance(v, str) for v in signature.values())):
        raise PolicyFileError(f"{where}: the 'signature' is malformed (expected an object of strings "
                              f"{', '.join(sorted(SIGNATURE_FIELDS))}); sign the export again with "
                              "`marsnav export MODEL.zip --sign KEY`")
    return metadata


def observation_names(metadata: dict[str, Any]) -> tuple[str, ...]:
    """The observation layout a policy's metadata names (the assignment's when it names none)."""
    section = metadata.get("observation", {})
    names = section.get("names", ASSIGNMENT_OBSERVATION) if isinstance(section, dict) else None
    if not isinstance(names, (list, tuple)) or not all(isinstance(name, str) for name in names):
        raise ValueError(f"the 'observation' section must name the layout as a list of strings, got {section!r}")
    names = tuple(names)
    layout_name(names)  # refuses an unknown layout by name
    return names


def policy_config(metadata: dict[str, Any], source: str) -> SystemConfig | None:
    """The system configuration a policy was trained with (None when its metadata has none)."""
    data = metadata.get("config")
    return None if data is None else SystemConfig.from_dict(data, f"{source}: config")


def check_observation(obs: ArrayLike, names: tuple[str, ...] = ASSIGNMENT_OBSERVATION) -> NDArray[np.float64]:
    """``obs`` as float64 of shape ``(d,)`` or ``(N, d)`` for the layout ``names``, or a
    ``ValueError`` saying what is wrong."""
    array = np.asarray(obs, dtype=np.float64)
    d = len(names)
    if array.ndim not in (1, 2) or array.shape[-1] != d:
        raise ValueError(
            f"observation must have shape ({d},) or (N, {d}) — [{', '.join(names)}] per rover — "
            f"got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[:3].tolist()
        raise ValueError(f"observation must be finite; non-finite entries at {bad}")
    return array


_ACTIVATIONS = {"tanh": np.tanh, "relu": lambda z: np.maximum(z, 0.0)}


class NumpyMLPPolicy:
    """The trained actor in plain numpy: features, hidden layers, output layer, clip.

    ``z = features(obs)`` (:func:`~marsnav.policy.preprocessing.features`); ``h_{i+1} = act(W_i h_i + c_i)``;
    ``mean = W_out [h, z_skip] + c_out`` (``z_skip``: the features the architecture's
    ``actor_skip`` names, none by default); ``action = clip(mean, low, high)``. Weights are
    float32 as trained and the layers compute in float32, as torch does (four times faster than
    float64 at campaign batch sizes); the features and the clip are float64.

    Attributes:
        metadata: the JSON metadata (architecture, features, observation layout, ``"config"``:
            the system configuration it was trained with, training settings, integrity).
        observation_names: the observation layout it reads.
        config: that system configuration (:class:`marsnav.system.SystemConfig`), or None.
        sha256: one digest of the weights and the metadata.
        path: the file it came from.
        signed_by: the id of the trusted key whose signature was verified (None: no trusted
            key was configured, :func:`load_policy`).
    """

    def __init__(self, arrays: dict[str, NDArray[Any]], metadata: dict[str, Any], path: Path | None = None) -> None:
        self.metadata = metadata
        self.path = path
        self.signed_by: str | None = None
        where = f" in {path}" if path is not None else ""
        try:
            self.observation_names = observation_names(metadata)
            self.config = policy_config(metadata, str(path or "policy"))
        except ValueError as error:
            raise PolicyFileError(f"policy metadata{where}: {error}") from None
        self.sha256 = policy_sha256(metadata) if INTEGRITY in metadata else None
        arch = metadata.get("architecture", {})
        if not isinstance(arch, dict):
            raise PolicyFileError(f"policy metadata{where}: the 'architecture' section must be an "
                                  f"object, got {type(arch).__name__}")
        activation = arch.get("activation")
        if activation not in _ACTIVATIONS:
            raise PolicyFileError(f"unsupported activation {activation!r}{where}; expected one of "
                                  f"{sorted(_ACTIVATIONS)}")
        self._activation = _ACTIVATIONS[activation]
        try:
            self._matrix = np.asarray(arrays["obs_matrix"], dtype=np.float64)
            self._offset = np.asarray(arrays["obs_offset"], dtype=np.float64)
            n_hidden = len(arch["hidden"])
            self._layers = [(np.asarray(arrays[f"hidden_{i}_weight"], dtype=np.float32),
                             np.asarray(arrays[f"hidden_{i}_bias"], dtype=np.float32)) for i in range(n_hidden)]
            self._out = (np.asarray(arrays["out_weight"], dtype=np.float32),
                         np.asarray(arrays["out_bias"], dtype=np.float32))
            self._low = np.asarray(arrays["action_low"], dtype=np.float64)
            self._high = np.asarray(arrays["action_high"], dtype=np.float64)
        except (KeyError, TypeError) as missing:
            raise PolicyFileError(f"weights{where} lack the array {missing}; export the policy again "
                                  "with `marsnav export`") from None
        d = len(self.observation_names)
        skip = arch.get("actor_skip", [])
        unknown = sorted(set(skip) - set(self.observation_names))
        if unknown:
            raise PolicyFileError(f"architecture{where} skips features {unknown} the observation lacks")
        # The affine features keep the observation's order, so a name's index is its feature's.
        self._skip = [self.observation_names.index(name) for name in skip]
        width = d + 2  # the affine features, then the target direction
        if self._matrix.shape != (d, d) or self._offset.shape != (d,):
            raise PolicyFileError(f"observation features{where} have shapes {self._matrix.shape} and "
                                  f"{self._offset.shape}, expected ({d}, {d}) and ({d},)")
        for i, (w, c) in enumerate([*self._layers, self._out]):
            if i == len(self._layers):
                width += len(self._skip)  # the output layer also sees the skipped features
            if w.ndim != 2 or w.shape[1] != width or c.shape != (w.shape[0],):
                raise PolicyFileError(f"layer {i}{where} has weight {w.shape} and bias {c.shape}, which "
                                      f"do not chain from width {width}")
            width = w.shape[0]
        if width != 2 or self._low.shape != (2,) or self._high.shape != (2,):
            raise PolicyFileError(f"network{where} outputs {width} values with action bounds "
                                  f"{self._low.shape} and {self._high.shape}; expected 2 and (2,)")
        if not (np.all(np.isfinite(self._low)) and np.all(np.isfinite(self._high)) and np.all(self._low < self._high)):
            raise PolicyFileError(f"action bounds{where} must be finite with low < high, got "
                                  f"{self._low.tolist()} and {self._high.tolist()}")
        for name, array in arrays.items():
            if np.issubdtype(np.asarray(array).dtype, np.number) and not np.all(np.isfinite(array)):
                raise PolicyFileError(f"array {name}{where} holds NaN or inf; export the policy again")

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Deterministic action for ``obs`` (d,) or (N, d); returns (2,) or (N, 2)."""
        z = features(check_observation(obs, self.observation_names), self._matrix, self._offset).astype(np.float32)
        h = z
        for w, c in self._layers:
            h = self._activation(h @ w.T + c)
        if self._skip:
            h = np.concatenate([h, z[..., self._skip]], axis=-1)
        mean = h @ self._out[0].T + self._out[1]
        return np.clip(mean.astype(np.float64), self._low, self._high)

    __call__ = act


def metadata_path(weights: Path) -> Path:
    """The JSON metadata beside an exported ``.npz`` (same name, ``.json``)."""
    return weights.with_suffix(".json")


def _read_json(text: bytes | str, where: str) -> Any:
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PolicyFileError(f"{where} is not valid JSON ({error}); export the policy again") from None
    except (RecursionError, ValueError):  # nested past the recursion limit; an int of > 4300 digits
        raise PolicyFileError(f"{where} is not policy metadata (it nests too deep or holds a number "
                              "too long to read); export the policy again") from None


def load_npz(path: str | Path) -> NumpyMLPPolicy:
    """Load an exported ``.npz`` + its ``.json``: numpy only, ``allow_pickle=False``, integrity checked."""
    path = Path(path)
    meta_file = metadata_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy weights {path} do not exist; export them with "
                                f"`marsnav export MODEL.zip --out {path}`")
    if not meta_file.is_file():
        raise FileNotFoundError(f"policy metadata {meta_file} (beside {path}) does not exist; it is "
                                "written by `marsnav export` together with the weights")
    metadata = _read_json(meta_file.read_bytes(), str(meta_file))
    try:
        with np.load(path, allow_pickle=False) as archive:
            for info in archive.zip.infolist():  # before anything is unpacked
                if info.file_size > MAX_MEMBER_BYTES:
                    raise PolicyFileError(f"policy weights {path}: {info.filename} would unpack to "
                                          f"{info.file_size / 2**20:.0f} MiB; it is not a marsnav policy")
            arrays = {name: archive[name] for name in archive.files}
    except PolicyFileError:
        raise
    except Exception as error:  # BadZipFile, CRC errors, truncated data, pickled arrays, ...
        raise PolicyFileError(f"policy weights {path} are corrupt or not an .npz of plain arrays "
                              f"({type(error).__name__}: {error}); export them again") from error
    return NumpyMLPPolicy(arrays, check_metadata(metadata, arrays, str(meta_file), str(path)), path)


def read_zip_metadata(path: str | Path) -> dict[str, Any] | None:
    """The metadata ``marsnav train`` stored inside an SB3 ``.zip`` (``None`` if it has none)."""
    try:
        with zipfile.ZipFile(path) as archive:
            if ZIP_METADATA_MEMBER not in archive.namelist():
                return None
            data = _member(archive, ZIP_METADATA_MEMBER, path)
    except (zipfile.BadZipFile, OSError) as error:
        raise PolicyFileError(f"{path} is not a readable SB3 model archive ({error}); retrain or "
                              "copy it again") from error
    return _read_json(data, f"{path}:{ZIP_METADATA_MEMBER}")


def read_zip_state(path: str | Path) -> dict[str, Any]:
    """The policy's tensors (``policy.pth``) of an SB3 ``.zip``, read with
    ``torch.load(weights_only=True)``: plain tensors only, no object from the file is built."""
    import torch

    try:
        with zipfile.ZipFile(path) as archive:
            data = _member(archive, "policy.pth", path)
    except (zipfile.BadZipFile, KeyError, OSError) as error:
        raise PolicyFileError(f"{path} has no readable policy.pth ({error}); retrain or copy it "
                              "again") from None
    try:
        with warnings.catch_warnings():  # torch's warnings about the pickle protocol of hostile files
            warnings.simplefilter("ignore")
            state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - weights_only refuses every object and any garbage
        # torch's own message advises weights_only=False, which would run the file's code: not
        # repeated here.
        raise PolicyFileError(f"{path}: policy.pth is not plain tensors (torch.load(weights_only=True) "
                              f"refused it: {type(error).__name__}), and marsnav never unpickles a file "
                              f"it is handed; {TRUSTED_ZIP_ADVICE}") from None
    if not isinstance(state, dict) or not all(isinstance(key, str) for key in state):
        raise PolicyFileError(f"{path}: policy.pth holds a {type(state).__name__}, not a state dict of "
                              f"named tensors; {TRUSTED_ZIP_ADVICE}")
    return state


_HIDDEN = "mlp_extractor.policy_net."


def _section(metadata: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    """A metadata section that must be a JSON object (read before the integrity check)."""
    value = metadata.get(key, {})
    if not isinstance(value, dict):
        raise PolicyFileError(f"{where}: the metadata's {key!r} section must be an object, got "
                              f"{type(value).__name__}")
    return value


def actor_arrays(state: dict[str, Any], metadata: dict[str, Any], where: str) -> dict[str, NDArray[np.float32]]:
    """The exported form's arrays from an SB3 PPO state dict (tensors or arrays): the fixed
    observation features (``features_extractor.matrix``/``offset``), the actor's hidden layers
    (``mlp_extractor.policy_net.{0, 2, ...}``) and its output layer (``action_net``), with the
    action box from the metadata. The critic and the log-std are training-only."""

    def array(key: str) -> NDArray[np.float32]:
        if key not in state:
            raise PolicyFileError(f"{where}: policy.pth has no {key!r}; it is not a marsnav PPO policy")
        value = state[key]
        try:
            value = value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value)
            return np.asarray(value, dtype=np.float32)
        except (TypeError, ValueError, RuntimeError, AttributeError) as error:
            raise PolicyFileError(f"{where}: policy.pth's {key!r} is not a dense numeric tensor "
                                  f"({type(error).__name__}: {error})") from None

    arrays = {"obs_matrix": array("features_extractor.matrix"), "obs_offset": array("features_extractor.offset")}
    layers = sorted({int(key[len(_HIDDEN):].split(".")[0]) for key in state if key.startswith(_HIDDEN)})
    for i, layer in enumerate(layers):
        arrays[f"hidden_{i}_weight"] = array(f"{_HIDDEN}{layer}.weight")
        arrays[f"hidden_{i}_bias"] = array(f"{_HIDDEN}{layer}.bias")
    arrays["out_weight"] = array("action_net.weight")
    arrays["out_bias"] = array("action_net.bias")
    clip = _section(metadata, "action_postprocessing", where).get("clip")
    if not (isinstance(clip, list) and len(clip) == 2 and all(isinstance(v, (int, float)) for v in clip)):
        raise PolicyFileError(f"{where}: the metadata's action_postprocessing.clip must be [low, high], got {clip!r}")
    arrays["action_low"] = np.full(2, clip[0], dtype=np.float32)
    arrays["action_high"] = np.full(2, clip[1], dtype=np.float32)
    hidden = [int(arrays[f"hidden_{i}_bias"].shape[0]) for i in range(len(layers))]
    declared = _section(metadata, "architecture", where).get("hidden")
    if declared != hidden:
        raise PolicyFileError(f"{where}: the metadata declares hidden layers {declared} but policy.pth "
                              f"holds {hidden}")
    return arrays


def load_zip(path: str | Path) -> NumpyMLPPolicy:
    """An SB3 ``.zip`` written by ``marsnav train`` as the numpy network, without unpickling."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SB3 model {path} does not exist; train one with `marsnav train`")
    metadata = read_zip_metadata(path)
    if metadata is None:
        raise PolicyFileError(f"{path} has no {ZIP_METADATA_MEMBER}: it was not written by `marsnav "
                              "train`, and reading it would mean unpickling it, which marsnav never "
                              f"does with a file it is handed; {TRUSTED_ZIP_ADVICE}")
    check_format(metadata, f"{path}:{ZIP_METADATA_MEMBER}")  # before anything else is read
    arrays = actor_arrays(read_zip_state(path), metadata, str(path))
    return NumpyMLPPolicy(arrays, check_metadata(metadata, arrays, f"{path}:{ZIP_METADATA_MEMBER}"), path)


def load_policy(path: str | Path, trusted_keys: Sequence[str | Path] = ()) -> NumpyMLPPolicy:
    """Load a policy from an exported ``.npz`` (or its ``.json``), or from an SB3 ``.zip``.

    Returns a :class:`NumpyMLPPolicy`: ``.act(obs)`` (obs ``(d,)`` or ``(N, d)`` of its
    ``observation_names`` → actions ``(2,)`` or ``(N, 2)``), ``.config`` (the system
    configuration it was trained with, or None) and ``.metadata``. Nothing in the file is
    executed. With ``trusted_keys`` (public key files,
    :func:`marsnav.policy.signing.configured_keys`) the policy must also carry a valid Ed25519
    signature by one of them (``.signed_by``: its key id); without, only its seal is checked.

    Raises:
        FileNotFoundError: the file (or the metadata beside a ``.npz``) does not exist.
        PolicyFileError (a ``ValueError``): the file is corrupt, refused, does not match its
            integrity record, or (with trusted keys) is not signed by one of them.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        path, suffix = path.with_suffix(".npz"), ".npz"
    if suffix == ".npz":
        policy = load_npz(path)
    elif suffix == ".zip":
        policy = load_zip(path)
    else:
        raise PolicyFileError(f"cannot load a policy from {path}: expected an exported .npz (or its .json) "
                              "or an SB3 .zip written by `marsnav train`")
    if trusted_keys:
        policy.signed_by = require_trusted(policy.metadata, trusted_keys, str(path))
    return policy


def require_trusted_file(spec: str | os.PathLike[str], key_files: Sequence[str | os.PathLike[str]]) -> str | None:
    """:func:`~marsnav.policy.signing.require_trusted` for the policy file ``spec`` of a
    deployment (``straight_line``, a baseline without a file, needs no signature); the id of the
    key that signed it."""
    if not key_files or str(spec) == "straight_line":
        return None
    return load_policy(spec, key_files).signed_by


def require_trusted_policy(policy: Any, key_files: Sequence[str | os.PathLike[str]], where: str) -> str | None:
    """:func:`~marsnav.policy.signing.require_trusted` for a loaded policy: one read from a file (a
    :class:`NumpyMLPPolicy`); a built-in baseline needs no signature."""
    if not key_files or not isinstance(policy, NumpyMLPPolicy):
        return None
    return require_trusted(policy.metadata, key_files, where)
