"""Train the rover policy with PPO, the safety filter in the loop (CleanRL-style, one file).

Read top to bottom: the settings (every knob, with why), the env (the closed loop on the F0 or
F1 plant, with the system configuration's filter), the metadata, the periodic held-out
evaluation, the network and the training loop, and what is written beside the run::

    runs/{exp_name}__{seed}__{unix_time}/
        settings.json     these settings + the system configuration (rules, rover, filter)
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

import stable_baselines3
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger, make_output_format
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecMonitor

from marsnav.compose.factory import build_stack, tangent_policy
from marsnav.compose.fidelities import episode_limit, make_plant
from marsnav.env.config import EnvConfig, RewardConfig
from marsnav.env.observation import LAYOUTS
from marsnav.env.rover_env import action_space, observation_space
from marsnav.env.scenario import ScenarioBatch
from marsnav.loop.vec_env import ClosedLoopVecEnv
from marsnav.policy.evaluation import EVAL_SEED, eval_scenarios, evaluate
from marsnav.policy.features import FixedAffineScaling, SkipActorCriticPolicy
from marsnav.policy.imitation import clone
from marsnav.policy.loading import (
    METADATA_FORMAT,
    actor_arrays,
    observation_names,
    read_zip_metadata,
    read_zip_state,
    seal,
)
from marsnav.policy.loading import ZIP_METADATA_MEMBER as METADATA_MEMBER
from marsnav.policy.predict import PredictPolicy
from marsnav.policy.preprocessing import affine_scaling, feature_names, scaling_metadata
from marsnav.system.config import SystemConfig

TRAINING_FIDELITIES = ("F0", "F1")
IMITATION_TEACHERS = ("", "tangent")


# ---------------------------------------------------------------------------------------------
# 1. Settings: everything a run depends on, in one place, saved as JSON beside the run.
# ---------------------------------------------------------------------------------------------
@dataclass
class TrainSettings:
    """One training run. Every field is a ``marsnav train --field-name`` option."""

    exp_name: str = "ppo_cbf"
    """Experiment name; the run directory is ``{exp_name}__{seed}__{unix_time}``."""
    fidelity: str = "F0"
    """The plant the policy learns on: ``F0`` (the assignment's kinematics: the rover moves by
    ``w*``) or ``F1`` (the deployed turn-or-drive unicycle with the configuration's controller:
    every cycle spent turning in place costs time, so the policy learns to turn rarely)."""
    observation: str = "assignment"
    """The observation layout: ``assignment`` ``[x, y, xT, yT, d, dx, dy]`` or ``heading``, which
    adds ``cos ψ, sin ψ`` (a unicycle's best direction depends on where it points)."""
    seed: int = 1
    """Seeds torch, PPO's sampling and the env's stream of training scenarios
    (``default_rng(seed)``). Held-out evaluation uses other seeds (see ``eval_seed``)."""
    total_timesteps: int = 300_000
    """Env steps (rover moves) of PPO, summed over all envs, after cloning (``imitate``). From a
    clone PPO's job is the last refinement (keeping clear of the filter), which its held-out
    curve shows done well within this; from scratch (``--imitate ''``) give it several times
    more."""
    n_envs: int = 64
    """Rovers stepped at once by the batched env. Many short rollouts decorrelate the batch and
    make a PPO update see hundreds of episodes."""

    init_from: str = ""
    """An SB3 ``.zip`` (e.g. ``models/ppo_cbf.zip``) whose actor and critic start this run
    (fine-tuning); its observation features are matched to this run's by name and the features
    it lacks start at weight 0, so the run begins as that policy. Read as plain tensors
    (``torch.load(weights_only=True)``): nothing from the file is executed. Empty: from scratch."""

    imitate: str = "tangent"
    """A teacher whose directions the actor is cloned from before PPO starts
    (:mod:`marsnav.policy.imitation`): ``tangent``, the tangent planner round the configuration's
    guarded disks (:func:`marsnav.compose.tangent_policy`). Empty: PPO alone."""
    imitation_rounds: int = 3
    """DAgger rounds: the first drives the teacher, the others the student being cloned."""
    imitation_steps: int = 1000
    """Vector steps per round (``n_envs`` transitions each)."""
    imitation_epochs: int = 30
    """Passes of the actor fit over the data gathered so far, per round."""
    imitation_action_norm: float = 3.0
    """Length of the cloned action (the teacher's unit direction times this): the exploration
    noise is ``exp(log_std_init) / imitation_action_norm`` radians of direction, and it stays
    inside the ``±action_bound`` box."""

    # -- reward ---------------------------------------------------------------------------------
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    """Reward weights (:class:`marsnav.env.RewardConfig`: the shipped design). The safety filter
    in the loop is the system configuration's (``filter.mode``; ``--no-filter`` turns it off)."""

    # -- network -------------------------------------------------------------------------------
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the actor and of the (separate) critic MLP."""
    activation: str = "tanh"
    """Hidden activation (``tanh`` or ``relu``); tanh gives a smooth direction field."""
    actor_skip: tuple[str, ...] = ()
    """Observation features (by name: ``cos_yaw``, ``sin_yaw``, ...) passed straight to the
    actor's output layer beside its last hidden layer. The heading there makes "keep going the
    way the rover points" one linear weight away (weight 0 at the start: a run initialised from
    a policy without the skip begins as that policy). Empty: a plain MLP."""
    action_bound: float = 5.0
    """Half side of the policy's action box. Only the action's direction matters (the control
    stack normalises it), so the box only clips, and a clipped component bends the direction:
    the assignment env's ±1 box clips most of what a trained policy outputs. A wide box leaves
    the deterministic action's direction exactly what the network computes."""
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
        self.actor_skip = tuple(str(n) for n in self.actor_skip)
        if isinstance(self.reward, dict):
            self.reward = RewardConfig(**self.reward)
        if self.fidelity not in TRAINING_FIDELITIES:
            raise ValueError(f"fidelity must be one of {TRAINING_FIDELITIES}, got {self.fidelity!r}")
        if self.observation not in LAYOUTS:
            raise ValueError(f"observation must be one of {sorted(LAYOUTS)}, got {self.observation!r}")
        unknown = sorted(set(self.actor_skip) - set(LAYOUTS[self.observation]))
        if unknown:
            raise ValueError(f"actor_skip names {unknown}, which the {self.observation} observation "
                             f"does not have ({', '.join(LAYOUTS[self.observation])})")
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"activation must be 'tanh' or 'relu', got {self.activation!r}")
        if (self.n_envs * self.n_steps) % self.batch_size:
            raise ValueError(f"batch_size={self.batch_size} must divide n_envs*n_steps="
                             f"{self.n_envs * self.n_steps} (a partial minibatch wastes samples)")
        if self.eval_seed == self.seed:
            raise ValueError("eval_seed must differ from seed: held-out scenarios are not training ones")
        if self.total_timesteps < 1 or self.n_envs < 1 or self.n_steps < 1:
            raise ValueError("total_timesteps, n_envs and n_steps must be positive")
        if not (math.isfinite(self.action_bound) and self.action_bound > 0):
            raise ValueError(f"action_bound must be a finite number > 0, got {self.action_bound!r}")
        if self.imitate not in IMITATION_TEACHERS:
            raise ValueError(f"imitate must be one of {IMITATION_TEACHERS} ('' for none), got {self.imitate!r}")
        if self.imitate:
            if min(self.imitation_rounds, self.imitation_steps, self.imitation_epochs) < 1:
                raise ValueError("imitation_rounds, imitation_steps and imitation_epochs must be positive")
            if not 0 < self.imitation_action_norm < self.action_bound:
                raise ValueError(f"imitation_action_norm must lie in (0, action_bound={self.action_bound}), "
                                 f"got {self.imitation_action_norm!r}: a cloned action must not be clipped")

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["net_arch"] = list(self.net_arch)
        data["actor_skip"] = list(self.actor_skip)
        return data

    @property
    def actor_skip_indices(self) -> list[int]:
        """Where the skipped features sit among the network's features (the affine part keeps
        the observation's order)."""
        return [self.observation_names.index(name) for name in self.actor_skip]

    @property
    def observation_names(self) -> tuple[str, ...]:
        return LAYOUTS[self.observation]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainSettings:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown training setting(s) {unknown}; the settings are {sorted(known)}")
        return cls(**data)


# ---------------------------------------------------------------------------------------------
# 2. The env: the closed loop on the chosen plant, with the configuration's filter in the loop.
# ---------------------------------------------------------------------------------------------
def make_env(settings: TrainSettings, config: SystemConfig):
    """The batched training env: ``n_envs`` rovers of ``settings.fidelity``'s plant stepped by
    the closed loop (:class:`marsnav.loop.vec_env.ClosedLoopVecEnv`), seeded by ``settings.seed``."""
    names = settings.observation_names
    rules = episode_limit(config, settings.fidelity)
    return ClosedLoopVecEnv(settings.n_envs, make_plant(settings.fidelity, settings.n_envs, config),
                            build_stack(config, settings.fidelity), rules, names,
                            observation_space(config.env, names), action_space(settings.action_bound),
                            seed=settings.seed,
                            reward_config=settings.reward)


# ---------------------------------------------------------------------------------------------
# 3. Metadata that travels with the weights (inside the .zip, and beside the exported .npz).
# ---------------------------------------------------------------------------------------------
def policy_metadata(settings: TrainSettings, config: SystemConfig) -> dict[str, Any]:
    """Everything needed to run the policy the way it was trained, as JSON."""
    names = settings.observation_names
    matrix, offset = affine_scaling(config.env.map_size_m, names)
    return {
        "format": METADATA_FORMAT,
        "name": settings.exp_name,
        "algorithm": f"PPO (stable-baselines3 {stable_baselines3.__version__})",
        "observation": {"names": list(names), "shape": [len(names)],
                        "units": "metres (d to the nearest boulder edge), unit vectors"},
        "observation_scaling": scaling_metadata(matrix, offset, names),
        "architecture": {"type": "mlp", "input_dim": len(names), "hidden": list(settings.net_arch),
                         "activation": settings.activation, "output_dim": 2,
                         "actor_skip": list(settings.actor_skip),
                         "output": "mean of a diagonal Gaussian (deterministic action)"},
        "action_postprocessing": {
            "clip": [-settings.action_bound, settings.action_bound],
            "description": "action = clip(mean, low, high), as SB3 predict(deterministic=True); the "
                           "control stack then normalises it to a unit direction u (zero means stay) "
                           "and the nominal velocity is env.speed_m_s * u",
        },
        "config": config.to_dict(),
        "training": {"seed": settings.seed, "eval_seed": settings.eval_seed, "fidelity": settings.fidelity,
                     "total_timesteps": settings.total_timesteps, "settings": settings.to_dict()},
    }


# ---------------------------------------------------------------------------------------------
# 4. Periodic held-out evaluation (an SB3 callback).
# ---------------------------------------------------------------------------------------------
def _make_eval_callback(scenarios: ScenarioBatch, settings: TrainSettings, config: SystemConfig,
                        csv_path: Path):
    class HeldOutEvalCallback(BaseCallback):
        """Every ``eval_freq`` env steps (and at the end): run the deterministic policy at the
        training fidelity with the training configuration on the same held-out scenarios; log
        success, collision, out-of-bounds, timeout and filter-intervention rates to SB3's logger
        (CSV, TensorBoard) and ``eval.csv``."""

        keys = ("success_rate", "collision_rate", "out_of_bounds_rate", "timeout_rate",
                "intervention_rate", "interventions_per_episode", "time_ratio_mean", "mean_time_s")

        def __init__(self) -> None:
            super().__init__()
            self.last_eval = -math.inf
            self.history: list[dict[str, Any]] = []

        def _evaluate(self) -> None:
            self.last_eval = self.num_timesteps
            policy = PredictPolicy(self.model, settings.observation_names)
            summary = evaluate(policy, scenarios, config, settings.fidelity)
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
            if self.num_timesteps - self.last_eval >= settings.eval_freq:
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            if self.num_timesteps != self.last_eval:
                self._evaluate()

    return HeldOutEvalCallback()


# ---------------------------------------------------------------------------------------------
# 5. Training.
# ---------------------------------------------------------------------------------------------
def policy_kwargs(settings: TrainSettings, map_size_m: float) -> dict[str, Any]:
    """SB3's policy keyword arguments: fixed observation features, separate actor and critic MLPs
    (also what export rebuilds the policy with to check it)."""
    matrix, offset = affine_scaling(map_size_m, settings.observation_names)
    skip = {"actor_skip": settings.actor_skip_indices} if settings.actor_skip else {}
    return dict(
        **skip,
        features_extractor_class=FixedAffineScaling,
        features_extractor_kwargs=dict(matrix=matrix.tolist(), offset=offset.tolist()),
        net_arch=dict(pi=list(settings.net_arch), vf=list(settings.net_arch)),
        activation_fn={"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[settings.activation],
        log_std_init=settings.log_std_init,
    )


def build_model(settings: TrainSettings, env, env_config: EnvConfig, verbose: int = 0):
    """The SB3 PPO model: fixed observation features, then separate actor and critic MLPs."""
    lr = (LinearSchedule(settings.learning_rate, 0.0, 1.0) if settings.anneal_lr
          else settings.learning_rate)
    return PPO(
        SkipActorCriticPolicy if settings.actor_skip else "MlpPolicy", env, learning_rate=lr, n_steps=settings.n_steps, batch_size=settings.batch_size,
        n_epochs=settings.n_epochs, gamma=settings.gamma, gae_lambda=settings.gae_lambda,
        clip_range=settings.clip_range, ent_coef=settings.ent_coef, vf_coef=settings.vf_coef,
        max_grad_norm=settings.max_grad_norm, policy_kwargs=policy_kwargs(settings, env_config.map_size_m),
        seed=settings.seed,
        device="cpu", verbose=verbose,
    )


def initialise_from(model, path: str | Path, names: tuple[str, ...]) -> None:  # noqa: ANN001 - an SB3 PPO
    """Load the actor and critic of the SB3 ``.zip`` at ``path`` into ``model`` (see
    :attr:`TrainSettings.init_from`); the log-std stays this run's ``log_std_init``."""
    source = read_zip_state(path)
    source_names = observation_names(read_zip_metadata(path) or {})
    old_features, new_features = feature_names(source_names), feature_names(names)
    missing = sorted(set(old_features) - set(new_features))
    if missing:
        raise ValueError(f"{path} reads observation features {missing} that this run's layout "
                         f"{list(names)} does not provide; pick a matching --observation")
    target = model.policy.state_dict()
    loaded = {}
    for key, tensor in source.items():
        if key.startswith(("features_extractor", "pi_features_extractor", "vf_features_extractor", "log_std")):
            continue  # fixed features and exploration noise belong to this run
        if key not in target:
            raise ValueError(f"{path} has a layer {key!r} this run's network lacks; give the same "
                             "--net-arch and --activation as the source")
        if key.endswith("_net.0.weight") and tensor.shape[1] != target[key].shape[1]:
            widened = torch.zeros_like(target[key])
            for column, name in enumerate(old_features):
                widened[:, new_features.index(name)] = tensor[:, column]
            tensor = widened
        elif key == "action_net.weight" and tensor.shape[1] < target[key].shape[1]:
            widened = torch.zeros_like(target[key])  # the skipped features start at weight 0
            widened[:, : tensor.shape[1]] = tensor
            tensor = widened
        if tensor.shape != target[key].shape:
            raise ValueError(f"{path}: layer {key} has shape {tuple(tensor.shape)}, this run's "
                             f"{tuple(target[key].shape)}; give the same --net-arch as the source")
        loaded[key] = tensor
    model.policy.load_state_dict(loaded, strict=False)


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


def train(settings: TrainSettings, config: SystemConfig | None = None) -> Path:
    """Run one training under ``config`` (its rules, filter and, at F1, controller); returns the
    run directory (see the module docstring for its files)."""
    config = config if config is not None else SystemConfig()
    torch.set_num_threads(settings.torch_threads)
    run_dir = new_run_dir(settings)
    (run_dir / "settings.json").write_text(json.dumps(
        {"settings": settings.to_dict(), "config": config.to_dict()}, indent=2) + "\n")

    # VecMonitor adds the episode returns and lengths SB3 logs as rollout/ep_*.
    env = VecMonitor(make_env(settings, config))
    model = build_model(settings, env, config.env)
    if settings.init_from:
        initialise_from(model, settings.init_from, settings.observation_names)
    start = time.time()
    cloning = None
    if settings.imitate:
        cloning = clone(model, env, tangent_policy(config), settings.observation_names,
                        settings.imitation_rounds, settings.imitation_steps,
                        settings.imitation_action_norm, settings.imitation_epochs, settings.seed)
    # CSV always (progress.csv); TensorBoard events in tb/ when tensorboard is installed.
    outputs = [make_output_format("csv", str(run_dir))]
    try:
        import tensorboard  # noqa: F401

        outputs.append(make_output_format("tensorboard", str(run_dir / "tb")))
    except ImportError:
        pass
    logger = Logger(str(run_dir), outputs)
    model.set_logger(logger)

    scenarios = eval_scenarios(settings.eval_episodes, settings.eval_seed, config.env)
    callback = _make_eval_callback(scenarios, settings, config, run_dir / "eval.csv")
    model.learn(total_timesteps=settings.total_timesteps, callback=callback,
                progress_bar=settings.progress_bar)
    wall = time.time() - start

    model.save(run_dir / "model.zip")
    metadata = policy_metadata(settings, config)
    metadata["training"]["wall_time_s"] = wall
    if cloning is not None:
        metadata["training"]["cloning"] = {"transitions": list(cloning.transitions), "loss": list(cloning.loss)}
    metadata["training"]["final_eval"] = callback.history[-1] if callback.history else None
    metadata = seal(metadata, actor_arrays(model.policy.state_dict(), metadata, str(run_dir)))
    with zipfile.ZipFile(run_dir / "model.zip", "a") as archive:
        archive.writestr(METADATA_MEMBER, json.dumps(metadata, indent=2))
    logger.close()
    plot_training_curve(run_dir, run_dir / "curve.png")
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
