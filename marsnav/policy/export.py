"""Export an SB3 PPO ``.zip`` to the deployment form: ``.npz`` of the actor's weights + ``.json``.

What is exported is exactly the computation of ``predict(obs, deterministic=True)``:
the fixed observation features (:mod:`marsnav.policy.preprocessing`) →
the actor's hidden layers → ``action_net`` (the Gaussian mean) → clip to the action space. The
critic and the log-std are training-only and are left out.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.policy.loading import (
    METADATA_FORMAT,
    NumpyMLPPolicy,
    PolicyFileError,
    load_npz,
    metadata_path,
    read_zip_metadata,
    weights_sha256,
)
from marsnav.policy.preprocessing import OBS_DIM, scaling_metadata


def _actor_arrays(model) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
    """The actor's arrays and its architecture, read from the live SB3 policy (the truth)."""
    import torch

    from marsnav.policy.features import FixedAffineScaling

    policy = model.policy
    if getattr(policy, "squash_output", False):
        raise PolicyFileError("squashed (tanh) Gaussian policies are not supported by the exporter")
    extractor = policy.pi_features_extractor
    if isinstance(extractor, FixedAffineScaling):
        matrix = extractor.matrix.detach().cpu().numpy()
        offset = extractor.offset.detach().cpu().numpy()
    else:
        raise PolicyFileError(f"cannot export features extractor {type(extractor).__name__}")
    arrays: dict[str, NDArray[np.float32]] = {"obs_matrix": matrix.astype(np.float32),
                                              "obs_offset": offset.astype(np.float32)}
    hidden: list[int] = []
    activations: set[str] = set()
    for module in policy.mlp_extractor.policy_net:
        if isinstance(module, torch.nn.Linear):
            i = len(hidden)
            arrays[f"hidden_{i}_weight"] = module.weight.detach().cpu().numpy().astype(np.float32)
            arrays[f"hidden_{i}_bias"] = module.bias.detach().cpu().numpy().astype(np.float32)
            hidden.append(int(module.out_features))
        elif isinstance(module, torch.nn.Tanh):
            activations.add("tanh")
        elif isinstance(module, torch.nn.ReLU):
            activations.add("relu")
        else:
            raise PolicyFileError(f"cannot export actor layer {type(module).__name__}")
    if len(activations) != 1:
        raise PolicyFileError(f"expected one activation in the actor, found {sorted(activations)}")
    arrays["out_weight"] = policy.action_net.weight.detach().cpu().numpy().astype(np.float32)
    arrays["out_bias"] = policy.action_net.bias.detach().cpu().numpy().astype(np.float32)
    space = model.action_space
    arrays["action_low"] = np.asarray(space.low, dtype=np.float32)
    arrays["action_high"] = np.asarray(space.high, dtype=np.float32)
    architecture = {"type": "mlp", "input_dim": OBS_DIM, "hidden": hidden,
                    "activation": activations.pop(), "output_dim": int(arrays["out_bias"].shape[0]),
                    "output": "mean of a diagonal Gaussian (deterministic action)"}
    return arrays, architecture


def export_policy(model_path: str | Path, out: str | Path | None = None, check_samples: int = 10_000,
                  seed: int = 0) -> dict[str, Any]:
    """Write ``out`` (``.npz``) and its ``.json`` metadata from the SB3 ``model_path``.

    After writing, the exported policy is reloaded through the numpy path and compared with SB3's
    ``predict(obs, deterministic=True)`` on ``check_samples`` random observations; an export
    that differs by more than 1e-5 is an error, not a file.

    Returns:
        The metadata written (with ``weights_file``, ``weights_sha256`` and ``export_check``).
    """
    from stable_baselines3 import PPO

    model_path = Path(model_path)
    if not model_path.is_file():
        raise FileNotFoundError(f"SB3 model {model_path} does not exist; train one with `marsnav train`")
    out = Path(out) if out is not None else model_path.with_suffix(".npz")
    if out.suffix != ".npz":
        raise ValueError(f"export target {out} must end in .npz (the metadata goes beside it as .json)")
    trained = read_zip_metadata(model_path) or {}
    try:
        model = PPO.load(model_path, device="cpu")
    except Exception as error:
        raise PolicyFileError(f"cannot load the SB3 model {model_path}: {error}") from error
    arrays, architecture = _actor_arrays(model)

    metadata: dict[str, Any] = dict(trained)
    metadata.update(
        format=METADATA_FORMAT,
        name=trained.get("name", model_path.stem),
        architecture=architecture,
        observation_scaling=scaling_metadata(arrays["obs_matrix"], arrays["obs_offset"]),
        filter=trained.get("filter"),
        source_model=model_path.name,
        weights_file=out.name,
        weights_sha256=weights_sha256(arrays),
    )
    metadata.setdefault("action_postprocessing", {
        "clip": [float(arrays["action_low"].min()), float(arrays["action_high"].max())],
        "description": "action = clip(mean, low, high), as SB3 predict(deterministic=True); the env "
                       "normalises it to a unit direction"})
    if "filter" not in trained:
        metadata["note"] = "the .zip had no marsnav metadata: filter, reward and env rules unknown"

    # The policy must be the same function in numpy: check before anything is written.
    rng = np.random.default_rng(seed)
    obs = random_observations(rng, check_samples)
    ours = NumpyMLPPolicy(arrays, metadata).act(obs)
    theirs = model.predict(obs, deterministic=True)[0]
    error = float(np.max(np.abs(ours - theirs))) if check_samples else 0.0
    if error > 1e-5:
        raise PolicyFileError(f"exported network differs from SB3 by {error:.3g} (> 1e-5) on random "
                              "observations; the exporter does not understand this model")
    metadata["export_check"] = {"samples": check_samples, "max_abs_error": error, "seed": seed}

    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **arrays)
    metadata_path(out).write_text(json.dumps(metadata, indent=2) + "\n", encoding="utf-8")
    load_npz(out)  # the file on disk round-trips (hash, shapes)
    return metadata


def random_observations(rng: np.random.Generator, n: int) -> NDArray[np.float32]:
    """``n`` random observations covering (and slightly exceeding) the map: positions in
    [-1, 26] m, target in [0, 25] m, edge distance in [-1, 35] m and a unit direction."""
    position = rng.uniform(-1.0, 26.0, size=(n, 2))
    target = rng.uniform(0.0, 25.0, size=(n, 2))
    distance = rng.uniform(-1.0, 35.0, size=(n, 1))
    angle = rng.uniform(-np.pi, np.pi, size=n)
    direction = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return np.concatenate([position, target, distance, direction], axis=-1).astype(np.float32)
