"""``marsnav report``: write ``docs/REPORT.md`` from ``models/``, ``results/`` and a deployment."""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "REPORT.md", help="default: %(default)s")
    parser.add_argument("--models", type=Path, default=ROOT / "models", help="default: %(default)s")
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="default: %(default)s")
    parser.add_argument("--deploy", type=Path, default=None,
                        help="a `marsnav deploy --out` directory (default: docs/deploy if present)")
    parser.add_argument("--parity", type=Path, default=None,
                        help="a `marsnav deploy --parity N` parity.json (F3 against F2; default: "
                        "docs/deploy/parity.json if present)")


def run(args: argparse.Namespace) -> int:
    from marsnav.cli import output_file
    from marsnav.report.build import build_report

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
