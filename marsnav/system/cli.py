"""``marsnav config show [--config FILE]``: the effective system configuration as JSON.

Prints ``{"config": {...}, "derived": {...}}``: every setting (the file's, over the defaults)
and every number computed from them (guarded radius, margins, F1 cycle limit, DiffDrive limits).
"""

from __future__ import annotations

import argparse
import json

from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=("show",), help="show: print the effective configuration")


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    print(json.dumps({"config": config.to_dict(), "derived": config.derived.to_dict()}, indent=2))
    return 0
