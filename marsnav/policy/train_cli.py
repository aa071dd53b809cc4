"""``marsnav train``: train a PPO policy, the safety filter in the loop by default.

Every field of :class:`marsnav.policy.train.TrainSettings` is an option (``--n-envs 32``,
``--fidelity F1``, ...), and every reward weight ``--reward-<name>`` (``--reward-correction-penalty
0.5``); the help text is the field's docstring. The system configuration (rules, rover, filter)
is ``--config``; ``--no-filter`` trains without the filter (the assignment's approach).
``--settings run/settings.json`` starts from a saved run's settings (options given on the
command line still win).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
from pathlib import Path
from typing import Any

from marsnav.cli import UsageError, output_dir
from marsnav.env.config import RewardConfig
from marsnav.policy.train import TrainSettings, train
from marsnav.system.io import load_config

REWARD_PREFIX = "reward_"


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (read from its source)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, after in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def _add_fields(parser: argparse.ArgumentParser, cls: type, prefix: str = "") -> None:
    docs = field_docs(cls)
    defaults = cls()
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(getattr(defaults, f.name)):
            continue  # nested settings get their own flags
        flag = "--" + (prefix + f.name).replace("_", "-")
        help_text = (docs.get(f.name, "") + f" (default: {getattr(defaults, f.name)!r})").replace("%", "%%")
        dest = prefix + f.name
        if f.type == "bool":
            parser.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS, help=help_text)
        elif f.type.startswith("tuple"):
            item = {"tuple[int, ...]": int, "tuple[str, ...]": str}[f.type]
            parser.add_argument(flag, dest=dest, type=item, nargs="+", default=argparse.SUPPRESS, help=help_text)
        else:
            kind = {"int": int, "float": float, "str": str}[f.type]
            parser.add_argument(flag, dest=dest, type=kind, default=argparse.SUPPRESS, help=help_text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--settings", type=Path, default=None,
                        help="JSON of a previous run (settings.json) to start from")
    parser.add_argument("--no-filter", action="store_true",
                        help="train without the safety filter (the assignment's approach): filter.mode none")
    _add_fields(parser, TrainSettings)
    _add_fields(parser, RewardConfig, REWARD_PREFIX)


def settings_from_args(args: argparse.Namespace) -> TrainSettings:
    """Defaults, then ``--settings`` JSON, then explicit options."""
    values: dict[str, Any] = {}
    if args.settings is not None:
        try:
            data = json.loads(args.settings.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"settings file {args.settings} does not exist") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ValueError(f"settings file {args.settings} is not valid JSON: {error}") from None
        if isinstance(data, dict) and isinstance(data.get("settings"), dict):
            data = data["settings"]  # a run's settings.json holds them under "settings"
        if not isinstance(data, dict):
            raise ValueError(f"settings file {args.settings} must hold a JSON object of training "
                             f"settings, got a {type(data).__name__}")
        values.update(data)
    names = {f.name for f in dataclasses.fields(TrainSettings)}
    values.update({k: v for k, v in vars(args).items() if k in names})
    try:
        reward = dict(values.get("reward", {}))
        reward.update({k[len(REWARD_PREFIX):]: v for k, v in vars(args).items() if k.startswith(REWARD_PREFIX)})
        values["reward"] = RewardConfig(**reward)
        return TrainSettings.from_dict(values)
    except (TypeError, ValueError, ArithmeticError) as error:  # a setting out of range or unknown
        raise UsageError(f"training settings: {error}") from None


def run(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    config = load_config(args.config)
    if settings.init_from and not Path(settings.init_from).is_file():
        raise FileNotFoundError(f"--init-from {settings.init_from} does not exist")
    output_dir(Path(settings.runs_dir), "--runs-dir")  # before hours of training, not after
    if args.no_filter:
        config = config.replace(**{"filter.mode": "none"})
    run_dir = train(settings, config)
    print(json.dumps({"run_dir": str(run_dir), "model": str(run_dir / "model.zip")}))
    return 0
