"""Paired sim-to-sim comparison of a ``marsnav verify`` campaign's F1, F2 and F2-dart rows.

Reads the campaign's shards (``OUT/shards/*.npz``), keeps the scenarios every row has finished
(so an interrupted campaign can be compared before ``--resume`` completes it) and prints one JSON
line per row (events, rover–boulder contacts, mean episode time, mean time over the oracle's
time at the configuration's speed) and one for F2 (MuJoCo) against F2-dart (DART), scenario by
scenario: how many end in the same event, and the relative difference of their times.

    python results/sim_to_sim/compare.py [OUT]        # OUT defaults to results/sim_to_sim
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np

from marsnav.env.rules import Event

SHARD = re.compile(r"(?P<row>F[0-9](?:-dart)?)-.+__(?P<lo>\d+)-(?P<hi>\d+)\.npz")


def episodes(out: Path) -> dict[str, dict[int, dict[str, float]]]:
    """``{fidelity: {scenario index: {event, time_s, contacts}}}`` from the shards."""
    rows: dict[str, dict[int, dict[str, float]]] = {}
    for path in sorted((out / "shards").glob("F*.npz")):
        match = SHARD.fullmatch(path.name)
        if match is None:
            continue
        data = np.load(path)
        for i, index in enumerate(range(int(match["lo"]), int(match["hi"]))):
            rows.setdefault(match["row"], {})[index] = {
                "event": int(data["event"][i]), "time_s": float(data["time_s"][i]),
                "contacts": float(data["extra_contacts"][i]) if "extra_contacts" in data.files else 0.0}
    return rows


def oracle_times(out: Path, speed_m_s: float) -> dict[int, float]:
    """The oracle's shortest-path time (s) per scenario index."""
    times: dict[int, float] = {}
    for path in (out / "shards").glob("oracle__*.npz"):
        lo = int(path.stem.split("__")[1].split("-")[0])
        for i, length_m in enumerate(np.load(path)["oracle_length_m"]):
            times[lo + i] = float(length_m) / speed_m_s
    return times


def main(out: Path) -> int:
    campaign = json.loads((out / "campaign.json").read_text())
    speed = float(campaign["config"]["env"]["speed_m_s"])
    rows, oracle = episodes(out), oracle_times(out, speed)
    if not rows:
        print(f"{out}: no shards yet", file=sys.stderr)
        return 1
    common = sorted(set.intersection(*(set(r) for r in rows.values())))
    print(json.dumps({"scenarios": len(common), "rows": sorted(rows)}))
    for name in sorted(rows):
        row = [rows[name][i] for i in common]
        events: dict[str, int] = {}
        for episode in row:
            label = Event(episode["event"]).label
            events[label] = events.get(label, 0) + 1
        reached = [i for i in common if rows[name][i]["event"] == Event.REACHED_TARGET]
        ratio = float(np.mean([rows[name][i]["time_s"] / oracle[i] for i in reached])) if reached else None
        print(json.dumps({"row": name, "events": events, "contacts": int(sum(e["contacts"] for e in row)),
                          "mean_time_s": round(float(np.mean([e["time_s"] for e in row])), 3),
                          "time_over_oracle_mean": None if ratio is None else round(ratio, 4)}))
    if "F2" in rows and "F2-dart" in rows:
        mujoco = np.array([rows["F2"][i]["time_s"] for i in common])
        dart = np.array([rows["F2-dart"][i]["time_s"] for i in common])
        same = sum(rows["F2"][i]["event"] == rows["F2-dart"][i]["event"] for i in common)
        print(json.dumps({"F2_vs_F2-dart": {
            "same_event": f"{same}/{len(common)}",
            "campaign_time_rel": round(float(mujoco.sum() / dart.sum() - 1.0), 4),
            "per_scenario_time_rel_mean": round(float(np.mean(mujoco / dart - 1.0)), 4),
            "per_scenario_time_rel_max_abs": round(float(np.max(np.abs(mujoco / dart - 1.0))), 4)}}))
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("results/sim_to_sim")))
