"""Export an SB3 PPO ``.zip`` to the deployment form: ``.npz`` of the actor's weights + ``.json``.

What is exported is exactly the computation of ``predict(obs, deterministic=True)``:
the fixed observation features (:mod:`marsnav.policy.preprocessing`) →
the actor's hidden layers → ``action_net`` (the Gaussian mean) → clip to the action space. The
critic and the log-std are training-only and are left out. Nothing in the zip is unpickled.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.policies import ActorCriticPolicy

from marsnav.env.observation import reads_heading
from marsnav.env.rover_env import action_space, observation_space
from marsnav.policy.features import SkipActorCriticPolicy
from marsnav.policy.loading import (
    INTEGRITY,
    PolicyFileError,
    actor_arrays,
    load_npz,
    load_zip,
    metadata_path,
    observation_names,
    read_zip_state,
    seal,
)
from marsnav.policy.signing import check_signature, public_key_of, read_private_key, sign_metadata
from marsnav.policy.train import TrainSettings, policy_kwargs
from marsnav.system.config import SystemConfig

EXPORTABLE_ADVICE = "export a .zip written by `marsnav train`"
"""What a refusal of :func:`training_settings` tells the user to do."""


def training_settings(metadata: dict[str, Any], where: str) -> TrainSettings:
    """The :class:`~marsnav.policy.train.TrainSettings` a policy was trained with
    (``metadata["training"]["settings"]``: what SB3's policy is rebuilt from), or a one-line
    :class:`PolicyFileError` naming the key that is missing or cannot be used (``where`` names
    the file)."""
    training = metadata.get("training")
    if not isinstance(training, dict):
        raise PolicyFileError(f"{where}: the metadata's 'training' section must be an object holding "
                              f"'settings', got {type(training).__name__}; {EXPORTABLE_ADVICE}")
    if "settings" not in training:
        raise PolicyFileError(f"{where}: the metadata lacks the key 'training.settings' (the training "
                              f"settings SB3's policy is rebuilt from to check the export); {EXPORTABLE_ADVICE}")
    settings = training["settings"]
    if not isinstance(settings, dict):
        raise PolicyFileError(f"{where}: the metadata's 'training.settings' must be an object, got "
                              f"{type(settings).__name__}; {EXPORTABLE_ADVICE}")
    try:
        return TrainSettings.from_dict(settings)
    except (TypeError, ValueError) as error:
        raise PolicyFileError(f"{where}: the metadata's 'training.settings' cannot be used ({error}); "
                              f"{EXPORTABLE_ADVICE}") from None


def sb3_predictor(metadata: dict[str, Any], state: dict[str, Any],  # noqa: ANN201 - an SB3 ActorCriticPolicy
                  where: str = "policy"):
    """SB3's own policy object, built afresh from the training settings in ``metadata`` and
    loaded with ``state``: ``predict(obs, deterministic=True)`` without unpickling any class.
    Metadata that cannot rebuild the network of ``state`` is a :class:`PolicyFileError`."""
    settings = training_settings(metadata, where)
    config = SystemConfig.from_dict(metadata["config"])
    names = observation_names(metadata)
    kind = SkipActorCriticPolicy if settings.actor_skip else ActorCriticPolicy
    policy = kind(observation_space(config.env, names), action_space(settings.action_bound), lambda _: 0.0,
                  **policy_kwargs(settings, config.env.map_size_m))
    try:
        policy.load_state_dict(state)
    except RuntimeError as error:  # torch: missing, unexpected or differently shaped tensors
        detail = "; ".join(line.strip() for line in str(error).splitlines() if line.strip())
        raise PolicyFileError(f"{where}: the metadata's 'training.settings' describe another network "
                              f"than policy.pth holds ({detail}); {EXPORTABLE_ADVICE}") from None
    policy.set_training_mode(False)
    return policy


def export_policy(model_path: str | Path, out: str | Path | None = None, check_samples: int = 10_000,
                  seed: int = 0, sign_key: str | Path | None = None) -> dict[str, Any]:
    """Write ``out`` (``.npz``) and its ``.json`` metadata from the SB3 ``model_path``.

    The zip is read without unpickling (its ``policy.pth`` as plain tensors and its marsnav
    metadata). Before anything is written, the numpy network is compared with SB3's
    ``predict(obs, deterministic=True)`` of the same tensors on ``check_samples`` random
    observations; an export that differs by more than 1e-5 is an error, not a file. With
    ``sign_key`` (an Ed25519 private key file, :mod:`marsnav.policy.signing`) the sealed metadata
    is signed; the key is read first, so a key that cannot sign costs no export.

    Returns:
        The metadata written (with ``weights_file``, ``export_check``, its integrity record and,
        signed, its ``signature``).
    """
    model_path = Path(model_path)
    out = Path(out) if out is not None else model_path.with_suffix(".npz")
    if out.suffix != ".npz":
        raise ValueError(f"export target {out} must end in .npz (the metadata goes beside it as .json)")
    private_key = None
    if sign_key is not None:
        private_key = read_private_key(sign_key)
    trained = load_zip(model_path)  # refuses a zip without marsnav metadata, checks its integrity
    training_settings(trained.metadata, str(model_path))  # what the check rebuilds SB3's policy from
    state = read_zip_state(model_path)
    arrays = actor_arrays(state, trained.metadata, str(model_path))
    names = trained.observation_names

    rng = np.random.default_rng(seed)
    map_size = (trained.config or SystemConfig()).env.map_size_m
    obs = random_observations(rng, check_samples, map_size, heading=reads_heading(names))
    error = 0.0
    if check_samples:
        theirs = sb3_predictor(trained.metadata, state, str(model_path)).predict(obs, deterministic=True)[0]
        error = float(np.max(np.abs(trained.act(obs) - theirs)))
    if error > 1e-5:
        raise PolicyFileError(f"exported network differs from SB3 by {error:.3g} (> 1e-5) on random "
                              "observations; the exporter does not understand this model")
    metadata = {k: v for k, v in trained.metadata.items() if k != INTEGRITY}
    metadata.update(source_model=model_path.name, weights_file=out.name,
                    export_check={"samples": check_samples, "max_abs_error": error, "seed": seed})
    metadata = seal(metadata, arrays)
    if private_key is not None:
        metadata = sign_metadata(metadata, private_key)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **arrays)
    metadata_path(out).write_text(json.dumps(metadata, indent=2) + "\n", encoding="utf-8")
    written = load_npz(out)  # the files on disk round-trip (integrity, shapes, signature)
    if private_key is not None:
        check_signature(written.metadata, [public_key_of(private_key, str(sign_key))], str(out))
    return metadata


def random_observations(rng: np.random.Generator, n: int, map_size_m: float,
                        heading: bool = False) -> NDArray[np.float32]:
    """``n`` random observations covering (and slightly exceeding) the map: positions in
    ``[-1, L + 1]`` m, target in ``[0, L]`` m, edge distance in ``[-1, 1.4 L]`` m, a unit
    direction and (``heading``) a unit heading."""
    position = rng.uniform(-1.0, map_size_m + 1.0, size=(n, 2))
    target = rng.uniform(0.0, map_size_m, size=(n, 2))
    distance = rng.uniform(-1.0, 1.4 * map_size_m, size=(n, 1))
    angle = rng.uniform(-np.pi, np.pi, size=n)
    parts = [position, target, distance, np.stack([np.cos(angle), np.sin(angle)], axis=-1)]
    if heading:
        yaw = rng.uniform(-np.pi, np.pi, size=n)
        parts.append(np.stack([np.cos(yaw), np.sin(yaw)], axis=-1))
    return np.concatenate(parts, axis=-1).astype(np.float32)
