"""Plug your own safety filter and your own plant into the closed loop, through the protocols of
``marsnav/interfaces.py`` (docs/USAGE.md, 2).

    python examples/my_filter_and_plant.py [--episodes N]

* ``CautiousFilter`` is a :class:`~marsnav.interfaces.VelocityFilter`: the configuration's CBF
  filter, then a speed cap within ``near_m`` of a guarded circle. Scaling a velocity the CBF
  accepted by a factor in [0, 1] keeps every barrier row inside the safe set (``a·w ≥ b`` with
  ``b ≤ 0`` there), so the proof of the filter still holds; ``certified_speed`` reports the cap too.
* ``SlipPlant`` is a :class:`~marsnav.interfaces.Plant`: F1's turn-then-drive kinematics with
  wheel slip (the rover covers ``1 - slip`` of the commanded distance).

Both run in :func:`marsnav.loop.closed_loop.run_closed_loop` with the shipped deployed policy, the
configuration it was trained with, and F1's time limit; numpy only (the slim install).
"""

from __future__ import annotations

import argparse

import numpy as np

from marsnav import resources
from marsnav.compose import assemble_stack, build_controller, build_filter, episode_limit
from marsnav.env import Event, sample_scenarios
from marsnav.interfaces import Command, FloatArray, Rows
from marsnav.loop.closed_loop import run_closed_loop
from marsnav.loop.plants import UnicyclePlant
from marsnav.policy import load_policy
from marsnav.system.io import resolve_config


class CautiousFilter:
    """The CBF filter, then at most ``cap_m_s`` within ``near_m`` of a guarded circle."""

    def __init__(self, inner, cap_m_s: float = 0.3, near_m: float = 1.5) -> None:
        self.inner, self.cap_m_s, self.near_m = inner, cap_m_s, near_m
        self.guarded_radius_m = inner.guarded_radius_m
        # The pocket rule (assemble_stack's pocket_near_m) reads the barriers' geometry; these are
        # the inner filter's barriers. A filter without them: pass pocket_near_m=None.
        self.barrier_radius_m = inner.barrier_radius_m
        self.barrier_wall_margin_m = inner.barrier_wall_margin_m
        self.map_size_m = inner.map_size_m

    def _limit(self, position: FloatArray, boulders: FloatArray) -> FloatArray:
        gap = np.linalg.norm(boulders - position[:, None, :], axis=-1).min(axis=1) - self.guarded_radius_m
        return np.where(gap < self.near_m, self.cap_m_s, np.inf)

    def filter(self, position: FloatArray, boulders: FloatArray, w_nom: FloatArray) -> FloatArray:
        w = self.inner.filter(position, boulders, w_nom)
        speed = np.linalg.norm(w, axis=1)
        scale = np.minimum(1.0, self._limit(position, boulders) / np.maximum(speed, 1e-12))
        return w * scale[:, None]

    def certified_speed(self, position: FloatArray, boulders: FloatArray, heading: FloatArray) -> FloatArray:
        return np.minimum(self.inner.certified_speed(position, boulders, heading), self._limit(position, boulders))

    def to_dict(self) -> dict[str, float | str]:
        return {"kind": "cautious", "cap_m_s": self.cap_m_s, "near_m": self.near_m, **self.inner.to_dict()}


class SlipPlant:
    """F1's kinematics, the commanded forward speed reduced by ``slip`` (yaw rate unchanged)."""

    def __init__(self, n: int, dt_s: float, slip: float = 0.1) -> None:
        self.inner, self.slip = UnicyclePlant(n, dt_s), slip

    def reset(self, rows: Rows, scenarios, yaw_rad: FloatArray) -> None:
        self.inner.reset(rows, scenarios, yaw_rad)

    def pose(self, rows: Rows) -> tuple[FloatArray, FloatArray]:
        return self.inner.pose(rows)

    def apply(self, rows: Rows, command: Command) -> None:
        linear = None if command.linear_m_s is None else command.linear_m_s * (1.0 - self.slip)
        self.inner.apply(rows, Command(command.velocity_m_s, linear, command.angular_rad_s))

    def advance(self, rows: Rows) -> None:
        self.inner.advance(rows)

    def trace(self, rows: Rows):
        return self.inner.trace(rows)

    def extras(self, rows: Rows) -> dict[str, list[object]]:
        return self.inner.extras(rows)

    def close(self) -> None:
        self.inner.close()


def run(episodes: int = 200, seed: int = 7) -> dict[str, dict[str, int]]:
    policy = load_policy(resources.shipped_policy(resources.DEPLOYED_POLICY))
    config = resolve_config(None, policy.config)  # its training configuration, made no weaker
    scenarios = sample_scenarios(np.random.default_rng(seed), episodes, config.env)
    rules = episode_limit(config, "F1")
    results = {}
    for name, safety_filter in (("cbf", build_filter(config)), ("cautious", CautiousFilter(build_filter(config)))):
        stack = assemble_stack(config.env, safety_filter, build_controller(config), config.derived.pocket_near_m)
        plant = SlipPlant(episodes, config.env.dt_s, slip=0.1)
        try:
            batch = run_closed_loop(plant, policy, stack, scenarios, rules)
        finally:
            plant.close()
        results[name] = {e.label: int(np.sum(batch.event == e)) for e in Event if e != Event.NONE}
        results[name]["mean_steps"] = float(np.mean(batch.steps))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    for name, counts in run(args.episodes).items():
        print(f"{name:8s} + 10% slip: {counts}")


if __name__ == "__main__":
    main()
