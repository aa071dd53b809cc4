"""``marsnav report``: write ``docs/REPORT.md`` from ``models/``, ``results/`` and a deployment.

Defaults: ``--models`` the shipped policies (:func:`marsnav.resources.models_dir`); ``--out`` and
``--results`` the checkout's ``docs/REPORT.md`` and ``results/``, when marsnav is an editable
install of a checkout (:func:`marsnav.resources.source_checkout`); an installed wheel has neither,
and without them the command says to pass them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from marsnav import resources
from marsnav.cli import UsageError, output_file
from marsnav.report.build import build_report


def _in_checkout(relative: str) -> Path | None:
    root = resources.source_checkout()
    return None if root is None else root / relative


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None,
                        help="default: the checkout's docs/REPORT.md (an editable install)")
    parser.add_argument("--models", type=Path, default=None,
                        help="default: the shipped policies (marsnav.resources.models_dir())")
    parser.add_argument("--results", type=Path, default=None,
                        help="campaign results (default: the checkout's results/, an editable install)")
    parser.add_argument("--deploy", type=Path, default=None,
                        help="a `marsnav deploy --out` directory (default: docs/deploy if present)")
    parser.add_argument("--parity", type=Path, default=None,
                        help="a `marsnav deploy --parity N` parity.json (F3 against F2; default: "
                        "docs/deploy/parity.json if present)")


def run(args: argparse.Namespace) -> int:
    for flag, name, relative in (("--out", "out", "docs/REPORT.md"), ("--results", "results", "results")):
        if getattr(args, name) is None:
            default = _in_checkout(relative)
            if default is None:
                raise UsageError(f"{flag} is required: its default is {relative} of a marsnav checkout "
                                 "(an editable install), and this marsnav is not one")
            setattr(args, name, default)
    args.models = args.models or resources.models_dir()
    output_file(args.out)  # a folder, a name too long, read-only: one line naming --out (exit 2)

    deploy = args.deploy
    if deploy is None and (args.out.parent / "deploy" / "summary.json").is_file():
        deploy = args.out.parent / "deploy"
    if deploy is not None and not (deploy / "summary.json").is_file():
        raise FileNotFoundError(f"deployment summary not found: {deploy / 'summary.json'}")
    parity = args.parity
    if parity is None and (args.out.parent / "deploy" / "parity.json").is_file():
        parity = args.out.parent / "deploy" / "parity.json"
    if parity is not None and not parity.is_file():
        raise FileNotFoundError(f"parity file not found: {parity}")
    path = build_report(args.out, args.models, args.results, deploy, parity)
    print(path)
    return 0
