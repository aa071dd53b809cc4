"""The DART step sweep behind the shipped worlds' ``<max_step_size>`` (``PHYSICS_STEP_S``).

``python scripts/dart_step_sweep.py [--steps 0.001 0.002 0.004 0.005] [--repeats 3]
[--out results/f2/dart_step_sweep.json]`` runs the open-loop tracking runs of
``marsnav bench sim`` (``marsnav.benchmarks.physics.TRACKING_RUNS``) in DART on the shipped world, once per
step, and prints a Markdown table: what each run covers, its difference from the first step's
(the reference, Gazebo's 1 ms default), and the speed against real time and against the
reference measured in the same run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.benchmarks.physics import tracking
from marsnav.sdf.world import PHYSICS_STEP_S, SHIPPED_WORLD
from marsnav.sim.dart import load_dart_world_text


def world_at(step_s: float) -> str:
    """The shipped world's text with ``<max_step_size>`` set to ``step_s``."""
    text = SHIPPED_WORLD.read_text(encoding="utf-8")
    shipped = f"<max_step_size>{PHYSICS_STEP_S:g}</max_step_size>"
    if shipped not in text:
        raise SystemExit(f"dart_step_sweep: {SHIPPED_WORLD} has no {shipped}; regenerate it with `marsnav world`")
    return text.replace(shipped, f"<max_step_size>{step_s:g}</max_step_size>")


def sweep(steps: list[float], repeats: int) -> list[dict]:
    rows = []
    for step_s in steps:
        text, name = world_at(step_s), f"{SHIPPED_WORLD.name} at {step_s:g} s"
        runs, speed = tracking(lambda text=text, name=name: load_dart_world_text(text, name), repeats)
        rows.append({"step_s": step_s, "tracking": runs, **speed})
    return rows


def table(rows: list[dict]) -> str:
    ref = rows[0]
    lines = [f"| step | 10 s straight (m) | turn (°) | turn after stop (°) | × real time (CPU) | × the {ref['step_s'] * 1e3:g} ms step |",
             "|---|---|---|---|---|---|"]
    for row in rows:
        t, r = row["tracking"], ref["tracking"]
        straight = t["straight"]["dx_m"]
        lines.append(
            f"| {row['step_s'] * 1e3:g} ms | {straight:.5f} ({1e3 * (straight - r['straight']['dx_m']):+.2f} mm) "
            f"| {t['turn']['turn_deg']:.3f} ({t['turn']['turn_deg'] - r['turn']['turn_deg']:+.3f}) "
            f"| {t['drive_stop_turn']['turn_deg']:.3f} ({t['drive_stop_turn']['turn_deg'] - r['drive_stop_turn']['turn_deg']:+.3f}) "
            f"| {row['x_real_time_cpu']:.1f} | {row['x_real_time_cpu'] / ref['x_real_time_cpu']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=float, nargs="+", default=[0.001, 0.002, 0.004, 0.005],
                        help="world steps (s); the first is the reference")
    parser.add_argument("--repeats", type=int, default=3, help="speed runs per step (median)")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    args = parser.parse_args()
    rows = sweep(args.steps, args.repeats)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"world": str(SHIPPED_WORLD.name), "repeats": args.repeats, "rows": rows},
                                       indent=1) + "\n")
    print(table(rows))


if __name__ == "__main__":
    main()
