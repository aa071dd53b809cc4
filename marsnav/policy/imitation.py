"""Behaviour cloning: PPO starts from a teacher's directions (DAgger rounds in the closed loop).

Why: PPO's reward tells a 3 % longer route from the shortest one only through small differences
in return, buried in the noise of its advantage estimates, so from scratch it learns "go to the
target, keep clear of boulders" quickly and the fine geometry of a tangent slowly. The tangent
planner (:class:`marsnav.controllers.TangentPolicy`) has that geometry and sees exactly what
the policy sees. Cloning it first and fine-tuning with PPO gives the policy the planner's routes
and lets PPO improve on what the planner does not know (the other boulders, the filter's
braking, the cost of turning at F1).

DAgger (Ross et al. 2011): round 0 drives the teacher; every later round drives the current
student and labels the observations it visits with the teacher's direction, so the student
learns to recover from its own mistakes; the student is refitted on everything gathered so far.
The label is the teacher's unit direction times ``action_norm``: the policy's Gaussian noise is
then ``std / action_norm`` radians of direction, and the box ``±action_bound`` never clips it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from marsnav.interfaces import Policy
from marsnav.policy.predict import PredictPolicy


@dataclass(frozen=True)
class CloningReport:
    """What cloning did: per round, transitions gathered so far and the final fit's loss
    (mean squared error of the actor's mean, action units²)."""

    transitions: tuple[int, ...]
    loss: tuple[float, ...]


def collect(env, teacher: Policy, driver: Policy | None, steps: int) -> tuple[NDArray[np.float32], NDArray[np.float64]]:  # noqa: ANN001 - a ClosedLoopVecEnv
    """Run ``env`` for ``steps`` vector steps driven by ``driver`` (the teacher when None) and
    return every observation it visited with the teacher's direction there (unit vectors)."""
    obs = env.reset()
    seen, labels = [], []
    for _ in range(steps):
        label = np.asarray(teacher.act(obs), dtype=np.float64)
        norm = np.hypot(label[:, 0], label[:, 1])
        label = label / np.where(norm > 0, norm, 1.0)[:, None]
        seen.append(obs.copy())
        labels.append(label)
        action = label if driver is None else np.asarray(driver.act(obs), dtype=np.float64)
        obs, _, _, _ = env.step(action)
    return np.concatenate(seen), np.concatenate(labels)


def fit_actor(policy, obs: NDArray[np.float32], targets: NDArray[np.float64], epochs: int,  # noqa: ANN001 - an SB3 policy
              batch_size: int, learning_rate: float, seed: int) -> float:
    """Fit the actor's mean to ``targets`` (``(n, 2)``, action units) by mean squared error;
    the critic and the log-std are left alone. Returns the last epoch's mean loss."""
    import torch

    generator = torch.Generator().manual_seed(seed)
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    optimiser = torch.optim.Adam(params, lr=learning_rate)
    y = torch.as_tensor(targets, dtype=torch.float32)
    # The features once, not in every minibatch of every epoch (a few seconds of a training): the
    # optimiser never changes them, and each row's features are the same, bit for bit, computed
    # in a minibatch or in the whole.
    with torch.no_grad():
        features = policy.extract_features(torch.as_tensor(obs, dtype=torch.float32), policy.pi_features_extractor)
    loss_value = float("nan")
    for _ in range(epochs):
        order = torch.randperm(len(features), generator=generator)
        total = 0.0
        for lo in range(0, len(features), batch_size):
            index = order[lo: lo + batch_size]
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features[index]))
            loss = torch.mean((mean - y[index]) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(index)
        loss_value = total / len(features)
    return loss_value


def clone(model, env, teacher: Policy, observation_names: tuple[str, ...], rounds: int,  # noqa: ANN001
          steps_per_round: int, action_norm: float, epochs: int, seed: int) -> CloningReport:
    """DAgger: ``rounds`` rounds of ``steps_per_round`` vector steps of ``env``, whose observation
    layout is ``observation_names`` (see the module docstring); the model's actor ends as the
    clone. The teacher reads the leading columns it names."""
    student = PredictPolicy(model, observation_names)
    all_obs: list[NDArray[np.float32]] = []
    all_labels: list[NDArray[np.float64]] = []
    transitions, losses = [], []
    model.policy.set_training_mode(True)
    for round_index in range(rounds):
        obs, labels = collect(env, teacher, None if round_index == 0 else student, steps_per_round)
        all_obs.append(obs)
        all_labels.append(labels)
        data, targets = np.concatenate(all_obs), np.concatenate(all_labels) * action_norm
        losses.append(fit_actor(model.policy, data, targets, epochs, batch_size=2048,
                                learning_rate=1e-3, seed=seed + round_index))
        transitions.append(len(data))
    model.policy.set_training_mode(False)
    return CloningReport(tuple(transitions), tuple(losses))
