"""Train the rover policy with PPO, the safety filter in the loop (CleanRL-style, one file).

Read top to bottom: the settings (every knob, with why), the filter, the env, the network, the
periodic held-out evaluation, the training loop, and what is written beside the run::

    runs/{exp_name}__{seed}__{unix_time}/
        settings.json     these settings + the resolved filter, reward and env rules
        model.zip         model.save(...): the SB3 deliverable (+ marsnav_policy.json inside)
        progress.csv      SB3's log (rollout/ep_rew_mean, train/*, eval/*)
        eval.csv          the held-out evaluations, one row each
        tb/               TensorBoard events (when tensorboard is installed)
        curve.png         training curve: held-out success and filter interventions vs steps

The defaults are the shipped ``models/ppo_cbf``: ``marsnav train`` retrains it from scratch.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.env.config import EnvConfig, RewardConfig
from marsnav.env.scenario import ScenarioBatch
from marsnav.policy.evaluation import EVAL_SEED, eval_scenarios, evaluate_f0
from marsnav.policy.loading import METADATA_FORMAT
from marsnav.policy.loading import ZIP_METADATA_MEMBER as METADATA_MEMBER
from marsnav.policy.preprocessing import affine_scaling, scaling_metadata

FILTER_CHOICES = ("deployment", "assignment", "none")


# ---------------------------------------------------------------------------------------------
# 1. Settings: everything a run depends on, in one place, saved as JSON beside the run.
# ---------------------------------------------------------------------------------------------
@dataclass
class TrainSettings:
    """One training run. Every field is a ``marsnav train --field-name`` option."""

    exp_name: str = "ppo_cbf"
    """Experiment name; the run directory is ``{exp_name}__{seed}__{unix_time}``."""
    seed: int = 1
    """Seeds torch, PPO's sampling and the env's stream of training scenarios
    (``default_rng(seed)``). Held-out evaluation uses other seeds (see ``eval_seed``)."""
    total_timesteps: int = 6_000_000
    """Env steps (rover moves) of training, summed over all envs. 6M rather than 3M: on the same
    seed the held-out time ratio went from 1.12× to 1.06× the straight-line bound and filter
    interventions from 0.74 to 0.28 per episode (about 6 minutes on 2 cores)."""
    n_envs: int = 64
    """Rovers stepped at once by the batched env. Many short rollouts decorrelate the batch and
    make a PPO update see hundreds of episodes."""

    # -- the safety filter in the loop ------------------------------------------------------
    filter: str = "deployment"
    """``deployment``: ``marsnav.safety.deployment_filter()``, guarding the physical footprint
    (boulder radius + footprint circumradius + margin), the filter the rover deploys with.
    ``assignment``: ``CBFFilter()`` guarding the assignment's 2 m. ``none``: the assignment's
    constant-speed env (``--no-filter``)."""

    # -- reward weights (marsnav.env.rules.reward) ------------------------------------------
    progress: float = 1.0
    """Per full step of distance gained towards the target square. The dense signal that teaches
    "go to the target"; potential-based, so it does not change the optimal policy."""
    step_penalty: float = 0.05
    """Paid every step. Progress alone pays the same for a detour as for the straight route once
    the target is reached; this makes every extra step cost, so the fastest route wins and
    stalling against the filter is never a way to wait out the episode."""
    success_bonus: float = 10.0
    """Paid on reaching the target: worth far more than any detour costs, so the policy never
    trades arrival for speed."""
    collision_penalty: float = 10.0
    """Paid on a hit (only reachable without a filter or with one smaller than the rule)."""
    out_of_bounds_penalty: float = 10.0
    """Paid on leaving the map: as bad as a hit."""
    correction_penalty: float = 2.0
    """Per unit of filter correction ``‖w* − w_nom‖ / v``. Large (two steps' progress for a
    full correction) so the policy plans its own clearance around the guarded disks and the
    filter is a backstop: a policy that drives into the guarded zone and lets the filter slide it
    along the boundary pays for every such step (and is slowed as well). Measured at 6M steps on
    the same seed (10,000 held-out scenarios): 1.0 gave 0.97 interventions per episode, a 1.073×
    straight-line time and one deadlock; 2.0 gives 0.28, 1.064× and every episode reaching the
    target. (At 3M steps, 3.0 gave 0.74 and 1.124×.)"""
    turn_penalty: float = 0.0
    """Per turning cycle the deployed rover would need between consecutive moves (heading change
    > 1°: ``ceil(Δθ / 10°)`` cycles), see :mod:`marsnav.policy.turn_penalty`. Deployment turns in
    place, so a wobbling direction costs real time there though none in the assignment's env.
    Off (0) in the shipped policy: measured weights 0.05–0.3 shortened deployment episodes only a
    little, and made the policy lean on the filter 3–6× more often with more timeouts (sliding
    along the filter's boundary is the smoothest way around a boulder)."""
    reward_scale: float = 0.1
    """Multiplies every weight above before the env sees them (the ratios are the design; this is
    the units). It keeps returns of order 1–5 instead of 10–60: actor and critic share one
    optimiser and one gradient-norm clip, and with unscaled returns the critic's loss gradient
    filled the clip, starving the actor; the first policies trained that way had near-zero,
    drifting action means in easy states (a 0.5 m dither beside the target until the timeout)."""

    # -- network -------------------------------------------------------------------------------
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the actor and of the (separate) critic MLP."""
    activation: str = "tanh"
    """Hidden activation (``tanh`` or ``relu``); tanh gives a smooth direction field."""
    log_std_init: float = -0.5
    """Initial log standard deviation of the Gaussian action (per component)."""

    # -- PPO hyperparameters -------------------------------------------------------------------
    learning_rate: float = 3e-4
    """Adam step size at the start of training."""
    anneal_lr: bool = True
    """Decay the learning rate linearly to 0, for a stable final policy."""
    n_steps: int = 128
    """Steps per env per rollout: rollout = ``n_envs · n_steps`` transitions per PPO update."""
    batch_size: int = 2048
    """Minibatch size of a gradient step."""
    n_epochs: int = 5
    """Passes over each rollout."""
    gamma: float = 0.99
    """Discount: a horizon of ~100 steps covers the longest route (a 33 m diagonal is 66 steps)."""
    gae_lambda: float = 0.95
    """GAE bias/variance trade-off."""
    clip_range: float = 0.2
    """PPO ratio clip."""
    ent_coef: float = 0.0
    """Entropy bonus; 0 because the Gaussian's learned std already explores enough here."""
    vf_coef: float = 0.5
    """Value loss weight."""
    max_grad_norm: float = 0.5
    """Gradient clipping."""

    # -- evaluation and housekeeping -----------------------------------------------------------
    eval_freq: int = 250_000
    """Held-out evaluation every this many env steps (and once at the end)."""
    eval_episodes: int = 1000
    """Held-out scenarios per evaluation (the same ones every time)."""
    eval_seed: int = EVAL_SEED
    """Seed of the held-out scenarios; must differ from ``seed``."""
    torch_threads: int = 1
    """``torch.set_num_threads``: a 64×64 MLP gains nothing from more, and the machine is shared."""
    runs_dir: str = "runs"
    """Where run directories are created."""
    progress_bar: bool = True
    """Show SB3's progress bar."""

    def __post_init__(self) -> None:
        self.net_arch = tuple(int(h) for h in self.net_arch)
        if self.filter not in FILTER_CHOICES:
            raise ValueError(f"filter must be one of {FILTER_CHOICES}, got {self.filter!r}")
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"activation must be 'tanh' or 'relu', got {self.activation!r}")
        if (self.n_envs * self.n_steps) % self.batch_size:
            raise ValueError(f"batch_size={self.batch_size} must divide n_envs*n_steps="
                             f"{self.n_envs * self.n_steps} (a partial minibatch wastes samples)")
        if self.eval_seed == self.seed:
            raise ValueError("eval_seed must differ from seed: held-out scenarios are not training ones")
        if self.total_timesteps < 1 or self.n_envs < 1 or self.n_steps < 1:
            raise ValueError("total_timesteps, n_envs and n_steps must be positive")

    @property
    def reward(self) -> RewardConfig:
        """The weights the env uses: each design weight times ``reward_scale``."""
        k = self.reward_scale
        return RewardConfig(progress=k * self.progress, step_penalty=k * self.step_penalty,
                            success_bonus=k * self.success_bonus,
                            collision_penalty=k * self.collision_penalty,
                            out_of_bounds_penalty=k * self.out_of_bounds_penalty,
                            correction_penalty=k * self.correction_penalty)

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["net_arch"] = list(self.net_arch)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainSettings:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown training setting(s) {unknown}; the settings are {sorted(known)}")
        return cls(**data)


# ---------------------------------------------------------------------------------------------
# 2. The safety filter (marsnav.safety, imported only when a run uses one).
# ---------------------------------------------------------------------------------------------
def make_filter(kind: str):
    """The filter of ``TrainSettings.filter``: a ``CBFFilter`` or ``None``."""
    if kind == "none":
        return None
    try:
        from marsnav import safety
    except ImportError as error:
        raise RuntimeError(f"filter={kind!r} needs marsnav.safety ({error}); train with --no-filter "
                           "until it is installed") from error
    return safety.deployment_filter() if kind == "deployment" else safety.CBFFilter()


def filter_from_dict(kwargs: dict[str, Any] | None):
    """Rebuild the filter a policy was trained with from its metadata (``None`` → no filter)."""
    if kwargs is None:
        return None
    from marsnav.safety import CBFFilter

    return CBFFilter(**kwargs)


# ---------------------------------------------------------------------------------------------
# 3. Metadata that travels with the weights (inside the .zip, and beside the exported .npz).
# ---------------------------------------------------------------------------------------------
def policy_metadata(settings: TrainSettings, filter_kwargs: dict[str, Any] | None,
                    env_config: EnvConfig) -> dict[str, Any]:
    """Everything needed to run the policy the way it was trained, as JSON."""
    matrix, offset = affine_scaling(env_config.map_size_m)
    import stable_baselines3

    return {
        "format": METADATA_FORMAT,
        "name": settings.exp_name,
        "algorithm": f"PPO (stable-baselines3 {stable_baselines3.__version__})",
        "observation": {"names": ["x", "y", "xT", "yT", "d", "dx", "dy"], "shape": [7],
                        "units": "metres (d to the nearest boulder edge), unit vector (dx, dy)"},
        "observation_scaling": scaling_metadata(matrix, offset),
        "architecture": {"type": "mlp", "input_dim": 7, "hidden": list(settings.net_arch),
                         "activation": settings.activation, "output_dim": 2,
                         "output": "mean of a diagonal Gaussian (deterministic action)"},
        "action_postprocessing": {
            "clip": [-1.0, 1.0],
            "description": "action = clip(mean, -1, 1), as SB3 predict(deterministic=True); the "
                           "env (or controller) then normalises it to a unit direction u (zero means "
                           "stay) and the nominal velocity is speed_m_s * u",
            "speed_m_s": env_config.speed_m_s,
        },
        "filter": filter_kwargs,
        "reward": settings.reward.to_dict(),
        "env": env_config.to_dict(),
        "training": {"seed": settings.seed, "eval_seed": settings.eval_seed,
                     "total_timesteps": settings.total_timesteps, "settings": settings.to_dict()},
    }


# ---------------------------------------------------------------------------------------------
# 4. Periodic held-out evaluation (an SB3 callback).
# ---------------------------------------------------------------------------------------------
class _PredictPolicy:
    """``.act(obs)`` = SB3's ``predict(obs, deterministic=True)`` (what deployment runs)."""

    def __init__(self, model) -> None:
        self.model = model

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]


def _make_eval_callback(scenarios: ScenarioBatch, safety_filter, env_config: EnvConfig,
                        eval_freq: int, csv_path: Path):
    from stable_baselines3.common.callbacks import BaseCallback

    class HeldOutEvalCallback(BaseCallback):
        """Every ``eval_freq`` env steps (and at the end): run the deterministic policy with the
        training filter on the same held-out scenarios; log success, collision, out-of-bounds,
        timeout and filter-intervention rates to SB3's logger (CSV, TensorBoard) and
        ``eval.csv``."""

        keys = ("success_rate", "collision_rate", "out_of_bounds_rate", "timeout_rate",
                "intervention_rate", "interventions_per_episode", "time_ratio_mean", "mean_time_s")

        def __init__(self) -> None:
            super().__init__()
            self.last_eval = -math.inf
            self.history: list[dict[str, Any]] = []

        def _evaluate(self) -> None:
            self.last_eval = self.num_timesteps
            summary = evaluate_f0(_PredictPolicy(self.model), scenarios, safety_filter, env_config)
            row = {"timesteps": self.num_timesteps, "time_s": time.time() - self.start_time,
                   **{k: summary[k] for k in self.keys}}
            self.history.append(row)
            for k in self.keys:
                self.logger.record(f"eval/{k}", summary[k])
            self.logger.dump(self.num_timesteps)
            new = not csv_path.exists()
            with csv_path.open("a", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=list(row))
                if new:
                    writer.writeheader()
                writer.writerow(row)

        def _on_training_start(self) -> None:
            self.start_time = time.time()

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last_eval >= eval_freq:
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            if self.num_timesteps != self.last_eval:
                self._evaluate()

    return HeldOutEvalCallback()


# ---------------------------------------------------------------------------------------------
# 5. Training.
# ---------------------------------------------------------------------------------------------
def build_model(settings: TrainSettings, env, env_config: EnvConfig, verbose: int = 0):
    """The SB3 PPO model: fixed observation scaling, then separate actor and critic MLPs."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import LinearSchedule

    from marsnav.policy.features import FixedAffineScaling

    matrix, offset = affine_scaling(env_config.map_size_m)
    policy_kwargs = dict(
        features_extractor_class=FixedAffineScaling,
        features_extractor_kwargs=dict(matrix=matrix.tolist(), offset=offset.tolist()),
        net_arch=dict(pi=list(settings.net_arch), vf=list(settings.net_arch)),
        activation_fn={"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[settings.activation],
        log_std_init=settings.log_std_init,
    )
    lr = (LinearSchedule(settings.learning_rate, 0.0, 1.0) if settings.anneal_lr
          else settings.learning_rate)
    return PPO(
        "MlpPolicy", env, learning_rate=lr, n_steps=settings.n_steps, batch_size=settings.batch_size,
        n_epochs=settings.n_epochs, gamma=settings.gamma, gae_lambda=settings.gae_lambda,
        clip_range=settings.clip_range, ent_coef=settings.ent_coef, vf_coef=settings.vf_coef,
        max_grad_norm=settings.max_grad_norm, policy_kwargs=policy_kwargs, seed=settings.seed,
        device="cpu", verbose=verbose,
    )


def new_run_dir(settings: TrainSettings) -> Path:
    """Create ``runs_dir/{exp_name}__{seed}__{unix_time}``; two runs started in the same second
    (parallel sweeps) get consecutive times instead of sharing or clobbering a directory."""
    root = Path(settings.runs_dir)
    root.mkdir(parents=True, exist_ok=True)
    stamp = int(time.time())
    while True:
        run_dir = root / f"{settings.exp_name}__{settings.seed}__{stamp}"
        try:
            run_dir.mkdir()  # atomic: exactly one process wins each name
            return run_dir
        except FileExistsError:
            stamp += 1


def train(settings: TrainSettings, env_config: EnvConfig | None = None) -> Path:
    """Run one training; returns the run directory (see the module docstring for its files)."""
    import torch
    from stable_baselines3.common.logger import Logger, make_output_format
    from stable_baselines3.common.vec_env import VecMonitor

    from marsnav.env.vec_env import MarsRoverVecEnv

    env_config = env_config or EnvConfig()
    torch.set_num_threads(settings.torch_threads)
    run_dir = new_run_dir(settings)

    safety_filter = make_filter(settings.filter)
    filter_kwargs = safety_filter.to_dict() if safety_filter is not None else None
    (run_dir / "settings.json").write_text(json.dumps(
        {"settings": settings.to_dict(), "filter": filter_kwargs, "reward": settings.reward.to_dict(),
         "env": env_config.to_dict()}, indent=2) + "\n")

    # The batched env (every rover stepped at once in numpy) with the filter in the loop;
    # VecMonitor adds the episode returns and lengths SB3 logs as rollout/ep_*.
    env = MarsRoverVecEnv(settings.n_envs, seed=settings.seed, safety_filter=safety_filter,
                          reward=settings.reward, config=env_config)
    if settings.turn_penalty:
        from marsnav.policy.turn_penalty import TurnPenalty

        env = TurnPenalty(env, settings.reward_scale * settings.turn_penalty)
    env = VecMonitor(env)
    model = build_model(settings, env, env_config)
    # CSV always (progress.csv); TensorBoard events in tb/ when tensorboard is installed.
    outputs = [make_output_format("csv", str(run_dir))]
    try:
        import tensorboard  # noqa: F401

        outputs.append(make_output_format("tensorboard", str(run_dir / "tb")))
    except ImportError:
        pass
    logger = Logger(str(run_dir), outputs)
    model.set_logger(logger)

    scenarios = eval_scenarios(settings.eval_episodes, settings.eval_seed, env_config)
    callback = _make_eval_callback(scenarios, safety_filter, env_config, settings.eval_freq,
                                   run_dir / "eval.csv")
    start = time.time()
    model.learn(total_timesteps=settings.total_timesteps, callback=callback,
                progress_bar=settings.progress_bar)
    wall = time.time() - start

    model.save(run_dir / "model.zip")
    metadata = policy_metadata(settings, filter_kwargs, env_config)
    metadata["training"]["wall_time_s"] = wall
    metadata["training"]["final_eval"] = callback.history[-1] if callback.history else None
    with zipfile.ZipFile(run_dir / "model.zip", "a") as archive:
        archive.writestr(METADATA_MEMBER, json.dumps(metadata, indent=2))
    logger.close()
    try:
        plot_training_curve(run_dir, run_dir / "curve.png")
    except ImportError:  # matplotlib is optional for training itself
        pass
    return run_dir


# ---------------------------------------------------------------------------------------------
# 6. The training curve.
# ---------------------------------------------------------------------------------------------
def plot_training_curve(run_dir: str | Path, out: str | Path) -> Path:
    """``curve.png``: episode return (training rollouts), held-out success rate and filter
    intervention rate vs env steps, from ``progress.csv`` and ``eval.csv``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)

    def read(name: str) -> list[dict[str, str]]:
        path = run_dir / name
        if not path.exists():
            return []
        with path.open() as handle:
            return list(csv.DictReader(handle))

    progress = [r for r in read("progress.csv") if r.get("rollout/ep_rew_mean")]
    evals = read("eval.csv")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4), dpi=100)
    if progress:
        ax1.plot([float(r["time/total_timesteps"]) for r in progress],
                 [float(r["rollout/ep_rew_mean"]) for r in progress], color="tab:blue")
    ax1.set(xlabel="env steps", ylabel="training episode return", title="return")
    ax1.grid(alpha=0.3)
    if evals:
        steps = [float(r["timesteps"]) for r in evals]
        ax2.plot(steps, [float(r["success_rate"]) for r in evals], "o-", label="success rate")
        ax2.plot(steps, [float(r["collision_rate"]) for r in evals], "s-", label="collision rate")
        ax2.plot(steps, [float(r["timeout_rate"]) for r in evals], "x-", label="timeout rate")
        ax2.plot(steps, [float(r["intervention_rate"]) for r in evals], "^-",
                 label="filter interventions / step")
        ax2.legend(fontsize=8)
    ax2.set(xlabel="env steps", ylim=(-0.02, 1.02), title="held-out evaluation")
    ax2.grid(alpha=0.3)
    fig.suptitle(run_dir.name, fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)
