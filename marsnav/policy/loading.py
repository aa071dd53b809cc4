"""Load a trained policy: the exported ``.npz`` (numpy only, the deployed path) or an SB3 ``.zip``.

``load_policy(path).act(obs)`` maps observations ``[x, y, xT, yT, d, dx, dy]`` (shape ``(7,)`` or
``(N, 7)``, metres) to actions (shape ``(2,)`` or ``(N, 2)``): the deterministic action of the
trained PPO policy, exactly what SB3's ``predict(obs, deterministic=True)`` returns (the Gaussian
mean clipped to ``[-1, 1]``). The env or the controller normalises it to a unit direction.

The ``.npz`` path imports no torch, reads the arrays with ``allow_pickle=False`` and checks their
SHA-256 against the metadata beside them: an SB3 ``.zip`` is a pickle and can run arbitrary code
when loaded, so the rover never opens one (DESIGN.md §10).
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from marsnav.policy.preprocessing import OBS_DIM, features

METADATA_FORMAT = "marsnav-policy/1"
ZIP_METADATA_MEMBER = "marsnav_policy.json"
"""Name of the metadata file ``marsnav train`` appends inside the SB3 ``.zip``."""


class PolicyFileError(ValueError):
    """A policy file is missing a part, corrupt, or does not match its metadata."""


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


def check_observation(obs: ArrayLike) -> NDArray[np.float64]:
    """``obs`` as float64 of shape ``(7,)`` or ``(N, 7)``, or a ``ValueError`` saying what is wrong."""
    array = np.asarray(obs, dtype=np.float64)
    if array.ndim not in (1, 2) or array.shape[-1] != OBS_DIM:
        raise ValueError(
            f"observation must have shape ({OBS_DIM},) or (N, {OBS_DIM}) — [x, y, xT, yT, d, dx, dy] "
            f"per rover — got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[:3].tolist()
        raise ValueError(f"observation must be finite; non-finite entries at {bad}")
    return array


_ACTIVATIONS = {"tanh": np.tanh, "relu": lambda z: np.maximum(z, 0.0)}


class NumpyMLPPolicy:
    """The exported actor in plain numpy: scaling, hidden layers, output layer, clip.

    ``z = features(obs)`` (:func:`~marsnav.policy.preprocessing.features`); ``h_{i+1} = act(W_i h_i + c_i)``; ``mean = W_out h + c_out``;
    ``action = clip(mean, low, high)``. Weights are float32 as trained; the arithmetic is float64.

    Attributes:
        metadata: the JSON metadata (architecture, scaling, ``"filter"``: the ``CBFFilter`` kwargs
            it was trained with or ``None``, reward, env rules, training settings, hash).
        path: the ``.npz`` file.
    """

    def __init__(self, arrays: dict[str, NDArray[Any]], metadata: dict[str, Any], path: Path | None = None) -> None:
        self.metadata = metadata
        self.path = path
        where = f" in {path}" if path is not None else ""
        arch = metadata.get("architecture", {})
        activation = arch.get("activation")
        if activation not in _ACTIVATIONS:
            raise PolicyFileError(f"unsupported activation {activation!r}{where}; expected one of "
                                  f"{sorted(_ACTIVATIONS)}")
        self._activation = _ACTIVATIONS[activation]
        try:
            self._matrix = np.asarray(arrays["obs_matrix"], dtype=np.float64)
            self._offset = np.asarray(arrays["obs_offset"], dtype=np.float64)
            n_hidden = len(arch["hidden"])
            self._layers = [(np.asarray(arrays[f"hidden_{i}_weight"], dtype=np.float64),
                             np.asarray(arrays[f"hidden_{i}_bias"], dtype=np.float64)) for i in range(n_hidden)]
            self._out = (np.asarray(arrays["out_weight"], dtype=np.float64),
                         np.asarray(arrays["out_bias"], dtype=np.float64))
            self._low = np.asarray(arrays["action_low"], dtype=np.float64)
            self._high = np.asarray(arrays["action_high"], dtype=np.float64)
        except KeyError as missing:
            raise PolicyFileError(f"weights{where} lack the array {missing}; re-export the policy "
                                  "with `marsnav export`") from None
        width = self._matrix.shape[0] + 2  # the affine features, then the target direction
        for i, (w, c) in enumerate([*self._layers, self._out]):
            if w.ndim != 2 or w.shape[1] != width or c.shape != (w.shape[0],):
                raise PolicyFileError(f"layer {i}{where} has weight {w.shape} and bias {c.shape}, which "
                                      f"do not chain from width {width}")
            width = w.shape[0]
        if self._matrix.shape[1:] != (OBS_DIM,) or width != 2:
            raise PolicyFileError(f"network{where} maps {self._matrix.shape[1:]} to {width}, not (7,) to 2")

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Deterministic action for ``obs`` (7,) or (N, 7); returns (2,) or (N, 2)."""
        z = features(check_observation(obs), self._matrix, self._offset)
        for w, c in self._layers:
            z = self._activation(z @ w.T + c)
        mean = z @ self._out[0].T + self._out[1]
        return np.clip(mean, self._low, self._high)

    __call__ = act


class SB3Policy:
    """An SB3 ``.zip`` behind the same interface (training tools only: loading it unpickles)."""

    def __init__(self, path: Path) -> None:
        from stable_baselines3 import PPO

        self.path = path
        try:
            self.model = PPO.load(path, device="cpu")
        except Exception as error:  # SB3 raises many kinds on a damaged archive
            raise PolicyFileError(f"cannot load the SB3 model {path}: {error}") from error
        metadata = read_zip_metadata(path)
        self.metadata = metadata if metadata is not None else {
            "format": "sb3-zip without marsnav metadata", "filter": None}

    def act(self, obs: ArrayLike) -> NDArray[np.float32]:
        """SB3's ``predict(obs, deterministic=True)`` for obs (7,) or (N, 7)."""
        array = check_observation(obs).astype(np.float32)
        return self.model.predict(array, deterministic=True)[0]

    __call__ = act


def read_zip_metadata(path: str | Path) -> dict[str, Any] | None:
    """The metadata ``marsnav train`` stored inside an SB3 ``.zip`` (``None`` if it has none)."""
    try:
        with zipfile.ZipFile(path) as archive:
            if ZIP_METADATA_MEMBER not in archive.namelist():
                return None
            return json.loads(archive.read(ZIP_METADATA_MEMBER).decode("utf-8"))
    except (zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PolicyFileError(f"{path} is not a readable SB3 model archive ({error}); retrain or "
                              "copy it again") from error


def metadata_path(weights: Path) -> Path:
    """The JSON metadata beside an exported ``.npz`` (same name, ``.json``)."""
    return weights.with_suffix(".json")


def load_npz(path: str | Path) -> NumpyMLPPolicy:
    """Load an exported ``.npz`` + its ``.json``: numpy only, ``allow_pickle=False``, hash checked."""
    path = Path(path)
    meta_file = metadata_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy weights {path} do not exist; export them with "
                                f"`marsnav export MODEL.zip --out {path}`")
    if not meta_file.is_file():
        raise FileNotFoundError(f"policy metadata {meta_file} (beside {path}) does not exist; it is "
                                "written by `marsnav export` together with the weights")
    try:
        metadata = json.loads(meta_file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PolicyFileError(f"policy metadata {meta_file} is not valid JSON ({error}); re-export "
                              "the policy") from error
    if not isinstance(metadata, dict) or metadata.get("format") != METADATA_FORMAT:
        raise PolicyFileError(f"{meta_file} is not marsnav policy metadata (format "
                              f"{metadata.get('format') if isinstance(metadata, dict) else None!r}, "
                              f"expected {METADATA_FORMAT!r})")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception as error:  # BadZipFile, CRC errors, truncated data, pickled arrays, ...
        raise PolicyFileError(f"policy weights {path} are corrupt or not an .npz of plain arrays "
                              f"({type(error).__name__}: {error}); re-export them") from error
    expected = metadata.get("weights_sha256")
    actual = weights_sha256(arrays)
    if expected != actual:
        raise PolicyFileError(f"policy weights {path} have SHA-256 {actual} but {meta_file} expects "
                              f"{expected}; the weights were modified or belong to another export — "
                              "re-export them with `marsnav export`")
    return NumpyMLPPolicy(arrays, metadata, path)


def load_policy(path: str | Path) -> NumpyMLPPolicy | SB3Policy:
    """Load a policy from an exported ``.npz`` (or its ``.json``), or from an SB3 ``.zip``.

    Returns an object with ``.act(obs)`` (obs (7,) or (N, 7) → actions (2,) or (N, 2)) and
    ``.metadata`` (``metadata["filter"]``: the ``CBFFilter`` keyword arguments the policy was
    trained with, ``None`` if it was trained without a filter).

    Raises:
        FileNotFoundError: the file (or the metadata beside a ``.npz``) does not exist.
        PolicyFileError (a ``ValueError``): the file is corrupt or its hash does not match.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        path, suffix = path.with_suffix(".npz"), ".npz"
    if suffix == ".npz":
        return load_npz(path)
    if suffix == ".zip":
        if not path.is_file():
            raise FileNotFoundError(f"SB3 model {path} does not exist; train one with `marsnav train`")
        return SB3Policy(path)
    raise ValueError(f"cannot load a policy from {path}: expected an exported .npz (or its .json) "
                     "or an SB3 .zip")
