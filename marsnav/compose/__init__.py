"""Composition: the components built from the system configuration and wired into episodes
(docs/ARCHITECTURE.md, "Layers").

* :mod:`~marsnav.compose.factory`: the filter, the controller, the control stack and the tangent
  planner baseline;
* :mod:`~marsnav.compose.fidelities`: the plant of each fidelity, its time limit
  (:func:`episode_limit`) and :func:`rollout`;
* :mod:`~marsnav.compose.rover_vec_env`: :class:`MarsRoverVecEnv`, the batched F0 env (SB3);
* :mod:`~marsnav.compose.filtered_env`: :class:`SafetyFilterWrapper`, the single env's stack
  (Gymnasium);
* :mod:`~marsnav.compose.episode`: one F2 episode with its log, plots, video and summary.

The two envs need Gymnasium (and SB3), which the deployed install does not have: import them
from their modules.
"""

from marsnav.compose.factory import (
    FIDELITIES,
    PHYSICS_OF,
    assemble_stack,
    build_controller,
    build_filter,
    build_stack,
    tangent_policy,
)
from marsnav.compose.fidelities import episode_limit, make_plant, rollout

__all__ = ["FIDELITIES", "PHYSICS_OF", "assemble_stack", "build_controller", "build_filter", "build_stack",
           "episode_limit", "make_plant", "rollout", "tangent_policy"]
