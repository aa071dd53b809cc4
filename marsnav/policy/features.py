"""The network's torch parts: the fixed observation features (torch twin of
:func:`marsnav.policy.preprocessing.features`) and the actor's optional feature skip.

They live in their own importable module because SB3 records the classes by reference in the
``.zip`` (marsnav itself never unpickles them: it reads the zip's plain tensors).
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor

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


class SkipMlpExtractor(MlpExtractor):
    """SB3's actor and critic MLPs, with some features passed straight to the actor's output.

    The actor's latent is ``concat(policy_net(z), z[skip])``: the action layer sees those
    features beside the last hidden layer, so a linear function of them (for the heading:
    "keep going the way you point") is one weight away instead of something the tanh layers
    must learn to reproduce.
    """

    def __init__(self, feature_dim: int, net_arch, activation_fn, device, skip: Sequence[int]) -> None:  # noqa: ANN001
        super().__init__(feature_dim, net_arch, activation_fn, device)
        self.skip = list(skip)
        self.latent_dim_pi += len(self.skip)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.policy_net(features), features[..., self.skip]], dim=-1)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)


class SkipActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` whose actor also sees the features ``actor_skip`` (indices into the
    features) at its output layer (:class:`SkipMlpExtractor`)."""

    def __init__(self, *args, actor_skip: Sequence[int] = (), **kwargs) -> None:  # noqa: ANN002, ANN003
        self.actor_skip = list(actor_skip)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = SkipMlpExtractor(self.features_dim, net_arch=self.net_arch,
                                              activation_fn=self.activation_fn, device=self.device,
                                              skip=self.actor_skip)
