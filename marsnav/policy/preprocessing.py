"""The fixed observation scaling that every copy of the policy applies first.

The raw observation ``[x, y, xT, yT, d, dx, dy]`` mixes metres on a 25 m map with a unit vector.
A fixed affine map ``z = M·obs + b`` brings every input to roughly ``[-1, 1]`` and hands the
network the target *offset* ``(xT − x, yT − y)`` directly, the quantity a go-to-goal law needs.
It is fixed (not VecNormalize running statistics) so that it is part of the exported weights,
identical in torch and in numpy, and cannot drift between training and deployment.

This module is numpy-only: the torch-free deployment path imports it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

OBS_DIM = 7
"""Length of the observation ``[x, y, xT, yT, d, dx, dy]``."""

FEATURE_NAMES: tuple[str, ...] = (
    "(x - L/2) / (L/2)",
    "(y - L/2) / (L/2)",
    "(xT - x) / (L/2)",
    "(yT - y) / (L/2)",
    "(d - 2) / 4",
    "dx",
    "dy",
)
"""What each row of :func:`affine_scaling` computes (``L`` = map side)."""


def affine_scaling(map_size_m: float = 25.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The matrix ``M`` (7, 7) and offset ``b`` (7,) of ``z = M·obs + b`` (see :data:`FEATURE_NAMES`).

    Why these rows: absolute position centred on the map (walls matter), target offset (where to
    go), obstacle edge distance centred on the 2 m guarded radius and divided by 4 m so the range
    that matters for avoidance (0–6 m) maps to about ``[-0.5, 1]``, and the unit direction as is.
    ``M`` is invertible: no information of the observation is lost.
    """
    half = map_size_m / 2.0
    matrix = np.zeros((OBS_DIM, OBS_DIM))
    offset = np.zeros(OBS_DIM)
    matrix[0, 0] = matrix[1, 1] = 1.0 / half
    offset[0] = offset[1] = -1.0
    matrix[2, 2] = matrix[3, 3] = 1.0 / half
    matrix[2, 0] = matrix[3, 1] = -1.0 / half
    matrix[4, 4] = 0.25
    offset[4] = -0.5
    matrix[5, 5] = matrix[6, 6] = 1.0
    return matrix, offset


def scaling_metadata(matrix: NDArray[np.float64], offset: NDArray[np.float64]) -> dict[str, Any]:
    """JSON description of the scaling (the arrays themselves also live in the weights file)."""
    return {
        "type": "affine",
        "formula": "z = matrix @ obs + offset",
        "input": ["x", "y", "xT", "yT", "d", "dx", "dy"],
        "features": list(FEATURE_NAMES),
        "matrix": np.asarray(matrix).tolist(),
        "offset": np.asarray(offset).tolist(),
    }
