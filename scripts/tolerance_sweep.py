"""The F1 alignment-tolerance sweep behind the default ``rover.align_tolerance_deg``.

``python scripts/tolerance_sweep.py [--episodes 10000] [--out results/f1_tolerance]`` runs one
``marsnav verify`` campaign per execution rule, the fixed-direction baselines (``straight_line``
and ``tangent``) with the deployment filter at F1, and writes ``table.md`` beside them: the
assignment's rule (1°) and the certified rule at 1°–20°. Each campaign directory keeps the
configuration file it ran with, so any row reproduces with ``marsnav verify --config``.
The learned policies are not swept: each is trained for one tolerance (``models/README.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from marsnav.cli import main as marsnav

RULES = [("assignment", 1.0), ("certified", 1.0), ("certified", 5.0), ("certified", 10.0),
         ("certified", 15.0), ("certified", 20.0)]
"""(execution, alignment tolerance in degrees) of each campaign."""


def sweep(out: Path, episodes: int, seed: int) -> str:
    lines = ["| execution | tolerance (°) | policy | success % | collisions | time / F1 reference mean "
             "| time / oracle mean | turn cycles / episode |", "|---|---|---|---|---|---|---|---|"]
    for execution, tolerance_deg in RULES:
        run = out / f"{execution}_{tolerance_deg:g}deg"
        run.mkdir(parents=True, exist_ok=True)
        config = run / "config.json"
        config.write_text(json.dumps({"rover": {"execution": execution, "align_tolerance_deg": tolerance_deg}}))
        code = marsnav(["verify", "--config", str(config), "--policies", "straight_line", "tangent",
                        "--fidelity", "F1", "--filter", "on", "--episodes", str(episodes), "--seed", str(seed),
                        "--out", str(run), "--resume", "--no-progress", "--no-plots"])
        if code:
            raise SystemExit(f"tolerance_sweep: marsnav verify exited with {code} for {run}")
        for row in json.loads((run / "summary.json").read_text())["rows"]:
            turns = row["extra_totals"]["turn_cycles"] / row["episodes"]
            lines.append(f"| {execution} | {tolerance_deg:g} | {row['policy']} | {100 * row['success_rate']:.2f} "
                         f"| {row['counts']['collision']} | {row['time_over_f1_reference']['mean']:.3f} "
                         f"| {row['time_over_oracle']['mean']:.3f} | {turns:.1f} |")
    table = "\n".join(lines) + "\n"
    (out / "table.md").write_text(table)
    return table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/f1_tolerance"))
    args = parser.parse_args(argv)
    print(sweep(args.out, args.episodes, args.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
