"""``marsnav train``: train a PPO policy, the safety filter in the loop by default.

Every field of :class:`marsnav.policy.train.TrainSettings` is an option (``--n-envs 32``,
``--correction-penalty 0.5``, ...), its help text the field's docstring; ``--no-filter`` trains
the assignment's approach (no filter). ``--settings run/settings.json`` starts from a saved run's
settings (options given on the command line still win).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
from pathlib import Path
from typing import Any

from marsnav.policy.train import FILTER_CHOICES, TrainSettings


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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    docs = field_docs(TrainSettings)
    parser.add_argument("--settings", type=Path, default=None,
                        help="JSON of a previous run (settings.json) to start from")
    parser.add_argument("--no-filter", dest="filter", action="store_const", const="none",
                        default=argparse.SUPPRESS,
                        help="train without the safety filter (the assignment's approach); same as --filter none")
    for f in dataclasses.fields(TrainSettings):
        flag = "--" + f.name.replace("_", "-")
        help_text = docs.get(f.name, "") + f" (default: {f.default!r})"
        help_text = help_text.replace("%", "%%")
        if f.type == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=argparse.SUPPRESS,
                                help=help_text)
        elif f.type.startswith("tuple"):
            parser.add_argument(flag, type=int, nargs="+", default=argparse.SUPPRESS, help=help_text)
        elif f.name == "filter":
            parser.add_argument(flag, choices=FILTER_CHOICES, default=argparse.SUPPRESS, help=help_text)
        else:
            kind = {"int": int, "float": float, "str": str}[f.type]
            parser.add_argument(flag, type=kind, default=argparse.SUPPRESS, help=help_text)


def settings_from_args(args: argparse.Namespace) -> TrainSettings:
    """Defaults, then ``--settings`` JSON, then explicit options."""
    values: dict[str, Any] = {}
    if args.settings is not None:
        try:
            data = json.loads(args.settings.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"settings file {args.settings} does not exist") from None
        except json.JSONDecodeError as error:
            raise ValueError(f"settings file {args.settings} is not valid JSON: {error}") from None
        values.update(data.get("settings", data))
    names = {f.name for f in dataclasses.fields(TrainSettings)}
    values.update({k: v for k, v in vars(args).items() if k in names})
    return TrainSettings.from_dict(values)


def run(args: argparse.Namespace) -> int:
    from marsnav.policy.train import train

    settings = settings_from_args(args)
    run_dir = train(settings)
    print(json.dumps({"run_dir": str(run_dir), "model": str(run_dir / "model.zip")}))
    return 0
