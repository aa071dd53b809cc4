"""The closed loop every fidelity runs (docs/ARCHITECTURE.md, "The closed loop").

* :mod:`~marsnav.loop.stack` — the decision of one control cycle (policy output → filter →
  controller → command), shared with the ROS ``motion_command`` node;
* :mod:`~marsnav.loop.plants` — the kinematic plants, F0 (holonomic) and F1 (unicycle);
* :mod:`~marsnav.loop.tracker` — the episode bookkeeping and the :class:`EpisodeBatch` result;
* :mod:`~marsnav.loop.closed_loop` — one cycle, and whole episodes (:func:`run_closed_loop`);
* :mod:`~marsnav.loop.vec_env` — the same cycle as a Stable-Baselines3 ``VecEnv`` (training).
"""
