"""An SB3 model as a policy of the closed loop (training's evaluation and DAgger both drive it)."""

from __future__ import annotations

import numpy as np


class PredictPolicy:
    """An SB3 model as a :class:`~marsnav.interfaces.Policy`: ``.act(obs)`` = its
    ``predict(obs, deterministic=True)`` (what deployment runs)."""

    def __init__(self, model, observation_names: tuple[str, ...]) -> None:  # noqa: ANN001
        self.model = model
        self.observation_names = observation_names

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]
