"""The fixed observation features every copy of the policy computes first (numpy twin).

The raw observation ``[x, y, xT, yT, d, dx, dy]`` (and, in the heading layout, ``cos ψ, sin ψ``)
mixes metres on a 25 m map with unit vectors.
The network sees fixed features instead:

* an affine map ``z = M·obs + b`` that brings every input to roughly ``[-1, 1]`` and hands the
  network the target *offset* ``(xT − x, yT − y)``, the quantity a go-to-goal law needs;
* the unit vector towards the target, ``(xT − x, yT − y) / max(‖·‖, ε)``. A tanh MLP cannot
  divide: from the offset alone its direction gets ill-conditioned as the offset shrinks, and a
  first trained policy dithered 0.5 m from the target square until the timeout. With the unit
  vector as an input that failure disappeared.

They are fixed (no VecNormalize running statistics) so that they are part of the exported
weights, identical in torch (:mod:`marsnav.policy.features`) and in numpy, and cannot drift
between training and deployment. This module is numpy-only: the deployed path imports it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from marsnav.env.observation import ASSIGNMENT_OBSERVATION

TARGET_DIRECTION_EPS_M = 1e-3
"""``ε`` of the target direction: below 1 mm from the target centre the vector shrinks to 0
continuously instead of dividing by ~0 (the rover has long stopped there)."""

_AFFINE_NAMES = {"x": "(x - L/2) / (L/2)", "y": "(y - L/2) / (L/2)", "xT": "(xT - x) / (L/2)",
                 "yT": "(yT - y) / (L/2)", "d": "(d - 2) / 4", "dx": "dx", "dy": "dy",
                 "cos_yaw": "cos_yaw", "sin_yaw": "sin_yaw"}
_DIRECTION_NAMES = ("(xT - x) / max(|xT - x, yT - y|, eps)", "(yT - y) / max(|xT - x, yT - y|, eps)")


def feature_names(names: tuple[str, ...] = ASSIGNMENT_OBSERVATION) -> tuple[str, ...]:
    """What each feature computes (``L`` = map side, ``eps`` = :data:`TARGET_DIRECTION_EPS_M`)."""
    return tuple(_AFFINE_NAMES[n] for n in names) + _DIRECTION_NAMES


def affine_scaling(map_size_m: float, names: tuple[str, ...] = ASSIGNMENT_OBSERVATION
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The matrix ``M`` (d, d) and offset ``b`` (d,) of the affine part ``z = M·obs + b``.

    Why these rows: absolute position centred on the map (walls matter), target offset (where to
    go), obstacle edge distance centred on the 2 m guarded radius and divided by 4 m so the range
    that matters for avoidance (0–6 m) maps to about ``[-0.5, 1]``, and the unit vectors as they
    are. ``M`` is invertible: no information of the observation is lost.
    """
    d = len(names)
    half = map_size_m / 2.0
    matrix = np.zeros((d, d))
    offset = np.zeros(d)
    matrix[0, 0] = matrix[1, 1] = 1.0 / half
    offset[0] = offset[1] = -1.0
    matrix[2, 2] = matrix[3, 3] = 1.0 / half
    matrix[2, 0] = matrix[3, 1] = -1.0 / half
    matrix[4, 4] = 0.25
    offset[4] = -0.5
    for i in range(5, d):
        matrix[i, i] = 1.0
    return matrix, offset


def features(obs: NDArray[np.floating], matrix: NDArray[np.floating], offset: NDArray[np.floating]
             ) -> NDArray[np.float64]:
    """Features of observations ``(..., d)`` → ``(..., d + 2)`` (float64)."""
    obs = np.asarray(obs, dtype=np.float64)
    affine = obs @ np.asarray(matrix, dtype=np.float64).T + np.asarray(offset, dtype=np.float64)
    to_target = obs[..., 2:4] - obs[..., 0:2]
    norm = np.maximum(np.hypot(to_target[..., 0], to_target[..., 1]), TARGET_DIRECTION_EPS_M)
    return np.concatenate([affine, to_target / norm[..., None]], axis=-1)


def scaling_metadata(matrix: NDArray[np.floating], offset: NDArray[np.floating],
                     names: tuple[str, ...] = ASSIGNMENT_OBSERVATION) -> dict[str, Any]:
    """JSON description of the features (the arrays themselves also live in the weights file)."""
    return {
        "type": "affine+target_direction",
        "formula": "z = concat(matrix @ obs + offset, (t - p) / max(|t - p|, eps)) with p = obs[0:2], "
                   "t = obs[2:4]",
        "eps_m": TARGET_DIRECTION_EPS_M,
        "input": list(names),
        "features": list(feature_names(names)),
        "matrix": np.asarray(matrix, dtype=np.float64).tolist(),
        "offset": np.asarray(offset, dtype=np.float64).tolist(),
    }
