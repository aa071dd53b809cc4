"""The campaign table in Markdown (what the README shows)."""

from __future__ import annotations

from typing import Any


def _pct(value: float) -> str:
    return f"{100.0 * value:.2f}"


def _num(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _bound(value: float) -> str:
    return f"{value:.2e}"


def _breaches(row: dict[str, Any]) -> str:
    """``k (bound)``: footprint breaches and their CP 95 % bound (``–`` in a summary written
    before the metric existed)."""
    if row.get("footprint_breaches") is None:
        return "–"
    return f"{row['footprint_breaches']:,} ({_bound(row['footprint_breach_cp95_upper'])})"


def _reference(row: dict[str, Any]) -> str:
    if "time_over_f1_reference" not in row:
        return "–"
    return f"{_num(row['time_over_f1_reference']['mean'])} · {_num(row['time_over_f1_lower_bound']['mean'])}"


def markdown_table(summary: dict[str, Any]) -> str:
    """One line per campaign row plus the oracle row, from a ``summary.json`` dictionary.

    Columns: fidelity, policy and filter (with its guarded radius), episodes, success rate with
    its Wilson 95% interval, collisions and the Clopper–Pearson 95% upper bound on the collision
    probability (the assignment's rule: the reference point), footprint breaches with their
    Clopper–Pearson 95% upper bound (the rover's body: the plan-view footprint swept over the path
    touching a boulder at F0 and F1, a physical contact at F2), out-of-map and timeout counts, time relative to the oracle (mean / p50 / p95,
    successful episodes; the oracle avoids the env's 2 m disks), mean time relative to the oracle
    around the row's own filter disks (the fastest possible while keeping that clearance), at F1
    and F2 the mean time relative to the F1 reference and to its lower bound (that oracle path
    executed turn-then-drive in whole cycles; its length at ``v`` plus the initial turn),
    smallest clearance to a boulder edge at the 1 Hz samples and along the segments (m), and
    filter interventions per episode.
    """
    header = ("| fidelity | policy + filter | episodes | success % (Wilson 95%) | collisions | "
              "P(collision) ≤ (CP 95%) | footprint breaches (CP 95%) | out of map | timeout | "
              "time / oracle mean · p50 · p95 | "
              "time / filter-radius oracle mean | time / F1 reference · lower bound mean | "
              "min clearance sample · segment (m) | interventions / ep |")
    rule = "|" + "|".join(["---"] * 14) + "|"
    lines = [header, rule]
    for row in summary["rows"]:
        counts, ratio = row["counts"], row["time_over_oracle"]
        low, high = row["success_wilson95"]
        collisions = f"{counts['collision']:,}"
        contacts = row.get("extra_episodes_nonzero", {}).get("contacts")
        if contacts is not None:  # F2: physical rover–boulder contacts, counted separately
            collisions += f" ({contacts:,} ep. with contact)"
        lines.append(
            f"| {row['fidelity']} | {row['label']} | {row['episodes']:,} | "
            f"{_pct(row['success_rate'])} ({_pct(low)}–{_pct(high)}) | {collisions} | "
            f"{_bound(row['collision_cp95_upper'])} | {_breaches(row)} | "
            f"{counts['out_of_bounds']:,} | {counts['timeout']:,} | "
            f"{_num(ratio['mean'])} · {_num(ratio['p50'])} · {_num(ratio['p95'])} | "
            f"{_num(row.get('time_over_filter_oracle', {}).get('mean'))} | "
            f"{_reference(row)} | "
            f"{_num(row['min_clearance_m']['min'])} · {_num(row['min_segment_clearance_m']['min'])} | "
            f"{row['interventions_per_episode']:.2f} |")
    oracle = summary.get("oracle")
    if oracle is not None:
        t = oracle["time_to_target_s"]
        lines.append(
            f"| – | {oracle['label']} | {oracle['episodes']:,} | {_pct(oracle['success_rate'])} | 0 | – | – | – | "
            f"{oracle['counts']['unreachable']:,} unreachable | 1 (mean time {_num(t['mean'], 1)} s) | – | – | – | – |")
    campaign = summary["campaign"]
    lines.append("")
    lines.append(f"Seed {campaign['seed']}, {campaign['episodes']:,} scenarios per row, marsnav "
                 f"{summary['marsnav_version']}; the oracle guards R = {campaign['oracle_radius_m']:.2f} m.")
    return "\n".join(lines)
