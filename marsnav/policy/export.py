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

from marsnav.env.observation import HEADING_OBSERVATION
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
from marsnav.system.config import SystemConfig


def sb3_predictor(metadata: dict[str, Any], state: dict[str, Any]):  # noqa: ANN201 - an SB3 ActorCriticPolicy
    """SB3's own policy object, built afresh from the training settings in ``metadata`` and
    loaded with ``state``: ``predict(obs, deterministic=True)`` without unpickling any class."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    from marsnav.env.rover_env import action_space, observation_space
    from marsnav.policy.train import TrainSettings, policy_kwargs

    settings = TrainSettings.from_dict(metadata["training"]["settings"])
    config = SystemConfig.from_dict(metadata["config"])
    names = observation_names(metadata)
    policy = ActorCriticPolicy(observation_space(config.env, names), action_space(), lambda _: 0.0,
                               **policy_kwargs(settings, config.env.map_size_m))
    policy.load_state_dict(state)
    policy.set_training_mode(False)
    return policy


def export_policy(model_path: str | Path, out: str | Path | None = None, check_samples: int = 10_000,
                  seed: int = 0) -> dict[str, Any]:
    """Write ``out`` (``.npz``) and its ``.json`` metadata from the SB3 ``model_path``.

    The zip is read without unpickling (its ``policy.pth`` as plain tensors and its marsnav
    metadata). Before anything is written, the numpy network is compared with SB3's
    ``predict(obs, deterministic=True)`` of the same tensors on ``check_samples`` random
    observations; an export that differs by more than 1e-5 is an error, not a file.

    Returns:
        The metadata written (with ``weights_file``, ``export_check`` and its integrity record).
    """
    model_path = Path(model_path)
    out = Path(out) if out is not None else model_path.with_suffix(".npz")
    if out.suffix != ".npz":
        raise ValueError(f"export target {out} must end in .npz (the metadata goes beside it as .json)")
    trained = load_zip(model_path)  # refuses a zip without marsnav metadata, checks its integrity
    state = read_zip_state(model_path)
    arrays = actor_arrays(state, trained.metadata, str(model_path))
    names = trained.observation_names

    rng = np.random.default_rng(seed)
    map_size = (trained.config or SystemConfig()).env.map_size_m
    obs = random_observations(rng, check_samples, map_size, heading=names == HEADING_OBSERVATION)
    error = 0.0
    if check_samples:
        theirs = sb3_predictor(trained.metadata, state).predict(obs, deterministic=True)[0]
        error = float(np.max(np.abs(trained.act(obs) - theirs)))
    if error > 1e-5:
        raise PolicyFileError(f"exported network differs from SB3 by {error:.3g} (> 1e-5) on random "
                              "observations; the exporter does not understand this model")
    metadata = {k: v for k, v in trained.metadata.items() if k != INTEGRITY}
    metadata.update(source_model=model_path.name, weights_file=out.name,
                    export_check={"samples": check_samples, "max_abs_error": error, "seed": seed})
    metadata = seal(metadata, arrays)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **arrays)
    metadata_path(out).write_text(json.dumps(metadata, indent=2) + "\n", encoding="utf-8")
    load_npz(out)  # the files on disk round-trip (integrity, shapes)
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
