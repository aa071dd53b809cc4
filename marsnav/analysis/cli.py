"""``marsnav analyze``: the heading loop with python-control, and what turning costs (F0 vs F1).

``marsnav analyze heading [--out DIR]`` writes ``heading.json`` and three PNGs;
``marsnav analyze f1-cost [--episodes N] [--seed S] [--filter KIND] [--out DIR]`` writes
``f1_cost.json``. Both print the JSON path and the headline numbers.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from marsnav.analysis.fidelity_cost import f1_cost_campaign
from marsnav.cli import output_dir
from marsnav.compose.factory import build_controller
from marsnav.system.config import FILTER_MODES
from marsnav.system.io import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="analysis", metavar="ANALYSIS", required=True)
    heading = sub.add_parser("heading", help="heading loop: transfer function, poles, step responses")
    heading.add_argument("--out", type=Path, default=Path("runs/analysis/heading"),
                         help="output directory (default: runs/analysis/heading)")
    cost = sub.add_parser("f1-cost", help="straight line + filter at F0 vs F1 on the same scenarios")
    cost.add_argument("--episodes", type=int, default=10_000, help="number of scenarios (default 10000)")
    cost.add_argument("--seed", type=int, default=0, help="seed of sample_scenarios (default 0)")
    cost.add_argument("--filter", choices=FILTER_MODES, default=None,
                      help="override the configuration's filter mode: assignment (the env's 2 m "
                      "disk), deployment (footprint and margins), none; a filter with only the "
                      "heading margin is filter {mode: deployment, footprint_m: 1, pose_error_m: 0} "
                      "in a --config file")
    cost.add_argument("--out", type=Path, default=Path("runs/analysis/f1_cost"),
                      help="output directory (default: runs/analysis/f1_cost)")


def run(args: argparse.Namespace) -> int:
    output_dir(args.out)  # a file, a name too long, read-only: one line naming --out (exit 2)
    config = load_config(args.config)
    if args.analysis == "heading":
        return _heading(args.out, config)
    return _f1_cost(args, config)


def _write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def _heading(out: Path, config) -> int:  # noqa: ANN001 - a SystemConfig
    # python-control and matplotlib (extra "verify"), only for this analysis
    from marsnav.analysis.heading_analysis import analyze_heading
    from marsnav.analysis.heading_plots import (
        plot_cycles_to_align,
        plot_pole_locus,
        plot_step_responses,
    )

    controller = build_controller(config)
    result = analyze_heading(controller)
    responses = result.pop("_responses")
    limits = result["controller"]
    plots = [
        plot_step_responses(responses, limits["max_turn_rate_deg_s"], limits["align_tolerance_deg"],
                            out / "step_responses.png"),
        plot_cycles_to_align(result["cycles_to_align"], out / "cycles_to_align.png"),
        plot_pole_locus(controller.dt_s, result["proportional_gain_per_s"], out / "pole_locus.png"),
    ]
    result["plots"] = [p.name for p in plots]
    path = _write(out / "heading.json", result)
    print(f"wrote {path} and {', '.join(str(p) for p in plots)}")
    print(f"plant P(z) = {result['plant']}, closed loop T(z) = {result['closed_loop']}; poles {result['closed_loop_poles']}; "
          + "; ".join(f"{s['turn_deg']:g}° aligns in {s['cycles_to_align']} cycles"
                      for s in result["step_responses"]))
    return 0


def _f1_cost(args: argparse.Namespace, config) -> int:  # noqa: ANN001 - a SystemConfig
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.filter is not None:
        config = config.replace(**{"filter.mode": args.filter})
    result = f1_cost_campaign(args.seed, args.episodes, config)
    path = _write(args.out / "f1_cost.json", result)
    print(f"wrote {path}")
    for name in ("f0", "f1"):
        s = result[name]
        mean = s["mean_time_to_target_s"]
        print(f"{name}: success {s['success_rate']:.4f} {s['counts']}, mean time to target "
              f"{mean if mean is None else round(mean, 2)} s, min clearance {s['min_clearance_m']:.6f} m")
    p = result["paired"]
    if p["episodes"]:
        print(f"paired ({p['episodes']} reached in both): F0 {p['mean_time_f0_s']:.2f} s, "
              f"F1 {p['mean_time_f1_s']:.2f} s (+{p['mean_extra_time_s']:.2f} s, "
              f"x{p['mean_time_ratio_f1_over_f0']:.3f}), {p['mean_turn_cycles']:.1f} turning cycles")
    return 0 if math.isfinite(result["f1"]["success_rate"]) else 1
