"""The SB3 features extractor: the fixed observation features inside the network (torch twin of
:func:`marsnav.policy.preprocessing.features`).

It lives in its own importable module because SB3 stores the class by reference in the ``.zip``;
loading a model needs ``marsnav.policy.features.FixedAffineScaling`` to exist under this name.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from marsnav.policy.preprocessing import TARGET_DIRECTION_EPS_M


class FixedAffineScaling(BaseFeaturesExtractor):
    """``z = concat(M·obs + b, unit vector to the target)`` with constant ``M`` (7, 7) and
    ``b`` (7,): 9 features, nothing trained (see :mod:`marsnav.policy.preprocessing`).

    Args:
        observation_space: the env's ``Box(7,)``.
        matrix: rows of ``M`` (nested lists so that the ``.zip`` stores them as JSON, not pickles).
        offset: ``b``.
    """

    def __init__(self, observation_space: gym.spaces.Box, matrix: Sequence[Sequence[float]],
                 offset: Sequence[float]) -> None:
        m = torch.as_tensor(matrix, dtype=torch.float32)
        b = torch.as_tensor(offset, dtype=torch.float32)
        if m.ndim != 2 or m.shape[1] != observation_space.shape[0] or b.shape != (m.shape[0],):
            raise ValueError(f"scaling matrix must be (d, {observation_space.shape[0]}) with an offset "
                             f"of length d; got {tuple(m.shape)} and {tuple(b.shape)}")
        super().__init__(observation_space, features_dim=int(m.shape[0]) + 2)
        # Buffers, not parameters: saved with the weights, never touched by the optimiser.
        self.register_buffer("matrix", m)
        self.register_buffer("offset", b)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        to_target = observations[..., 2:4] - observations[..., 0:2]
        norm = torch.linalg.vector_norm(to_target, dim=-1, keepdim=True).clamp_min(TARGET_DIRECTION_EPS_M)
        return torch.cat([observations @ self.matrix.T + self.offset, to_target / norm], dim=-1)
