"""``docs/REPORT.md``, generated: every number comes from a file in ``models/``, ``results/`` or a
deployment directory, and the page says which file. Nothing here is typed by hand except prose.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

from marsnav.deploy.params import TOPICS
from marsnav.system.config import SystemConfig
from marsnav.verification.envelope import budget_text
from marsnav.verification.report import markdown_table

DEPLOY_FILES = ("trajectory.png", "orientation.png", "obstacle_distance.png", "rover.mp4",
                "rover_log.txt", "summary.json")


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k}={_fmt(v)}" for k, v in value.items())
    return "–" if value is None else str(value)


def _table(rows: list[tuple[str, Any]], header: tuple[str, str] = ("quantity", "value")) -> str:
    lines = [f"| {header[0]} | {header[1]} |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in rows]
    return "\n".join(lines)


def ros_graph_mermaid() -> str:
    """The nodes and topics of the ROS graph as a Mermaid flowchart (from the topic table)."""
    t = TOPICS
    return "\n".join([
        "```mermaid",
        "flowchart LR",
        '    sim["sim<br/>(or Gazebo + ros_gz_bridge)"]',
        '    det["obstacle_detector"]',
        '    mc["motion_command<br/>policy → CBF filter → heading controller"]',
        '    wd["command_watchdog<br/>zero Twist when commands stop"]',
        f'    sim -- "{t["pose"]}<br/>geometry_msgs/Pose, 1 Hz" --> det',
        f'    sim -- "{t["pose"]}" --> mc',
        f'    det -- "{t["distance"]}<br/>std_msgs/Float32" --> mc',
        f'    det -- "{t["direction"]}<br/>geometry_msgs/Pose" --> mc',
        f'    mc -- "{t["cmd_vel"]}<br/>geometry_msgs/Twist" --> sim',
        f'    mc -- "{t["cmd_vel"]}" --> wd',
        f'    wd -- "{t["stop_cmd_vel"]}<br/>geometry_msgs/Twist" --> sim',
        f'    sim -. "{t["clock"]}<br/>rosgraph_msgs/Clock" .-> det',
        f'    sim -. "{t["clock"]}" .-> mc',
        f'    sim -. "{t["clock"]}" .-> wd',
        "```",
    ])


def training_section(models: Path, doc_dir: Path) -> str:
    metas = sorted(p for p in models.glob("*.json")
                   if not p.name.endswith((".train.json", ".eval.json")) and p.with_suffix(".npz").exists())
    if not metas:
        return f"No exported policy metadata in `{_rel(models, doc_dir)}/` yet (run the training and `marsnav export`)."
    parts = []
    for meta_path in metas:
        meta = json.loads(meta_path.read_text())
        name = meta_path.stem
        arch = meta.get("architecture", {})
        training = meta.get("training", {})
        parts.append(f"### Policy `{name}` (source: `{_rel(meta_path, doc_dir)}`)\n")
        parts.append(_table([
            ("algorithm", meta.get("algorithm")),
            ("network", f"MLP {arch.get('input_dim')} → {arch.get('hidden')} → {arch.get('output_dim')}, "
                        f"{arch.get('activation')}"),
            ("observation", ", ".join(meta.get("observation", {}).get("names", []))),
            ("total timesteps", training.get("total_timesteps")),
            ("training seed", training.get("seed")),
            ("training fidelity", training.get("fidelity", "F0")),
            ("safety filter in training", _filter_text(meta.get("config"))),
        ]))
        reward = meta.get("reward")
        if reward:
            parts.append("\nReward weights (see `marsnav/env/rules.py::reward` for why each term):\n")
            parts.append(_table(sorted(reward.items()), ("term", "weight")))
        settings = training.get("settings") or {}
        hyper = {k: v for k, v in settings.items() if not isinstance(v, dict)}
        if hyper:
            parts.append("\nPPO and training settings:\n")
            parts.append(_table(sorted(hyper.items()), ("setting", "value")))
        curve = meta_path.with_name(f"{name}.curve.png")
        if curve.exists():
            parts.append(f"\n![training curve of {name}]({_rel(curve, doc_dir)})\n")
        evals = meta_path.with_name(f"{name}.eval.json")
        if evals.exists():
            parts.append(_evaluations(json.loads(evals.read_text()), evals, doc_dir))
        parts.append("")
    return "\n".join(parts)


def _filter_text(config: dict[str, Any] | None) -> str:
    """The filter a stored configuration names, e.g. ``deployment (R = 2.652 m)``."""
    if config is None:
        return "unknown"
    system = SystemConfig.from_dict(config)
    radius = system.derived.guarded_radius_m
    return system.filter.mode + ("" if radius is None else f" (R = {radius:.3f} m)")


def _evaluations(data: dict[str, Any], path: Path, doc_dir: Path) -> str:
    rows = data.get("evaluations", {})
    if not rows:
        return ""
    keys = [k for k in ("episodes", "success_rate", "collision_rate", "out_of_bounds_rate", "timeout_rate",
                        "time_ratio_mean") if any(k in r for r in rows.values())]
    lines = [f"\nHeld-out evaluation (source: `{_rel(path, doc_dir)}`):\n",
             "| run | " + " | ".join(keys) + " | command |", "|" + "---|" * (len(keys) + 2)]
    for label, r in rows.items():
        lines.append(f"| {label} | " + " | ".join(_fmt(r.get(k)) for k in keys) + f" | `{r.get('command', '')}` |")
    return "\n".join(lines)


def _in_sweep(path: Path, results: Path) -> bool:
    """Whether a campaign's ``summary.json`` is one magnitude of a ``marsnav stress`` sweep (its
    folder's parent holds the ``envelope.json``): the envelope section reports those."""
    return path.parent.parent != results.parent and (path.parent.parent / "envelope.json").exists()


def envelope_section(results: Path, doc_dir: Path) -> str:
    """One table from every ``envelope.json`` under ``results``: where each swept disturbance
    starts to breach the footprint, beside the budget the configuration certifies."""
    envelopes = sorted(results.rglob("envelope.json")) if results.is_dir() else []
    if not envelopes:
        return f"No disturbance sweeps in `{_rel(results, doc_dir)}/` yet (run `marsnav stress`)."
    lines = ["| disturbance | row | magnitudes | episodes each | certified budget | largest magnitude "
             "without a breach | first breach | breaches there (CP 95 %) | success there |",
             "|---|---|---|---|---|---|---|---|---|"]
    figures = []
    for path in envelopes:
        data = json.loads(path.read_text())
        for row in data["rows"]:
            points, first = row["points"], row["first_breach"]
            clean = [p["value"] for p in points if first is None or p["value"] < first]
            at = next((p for p in points if p["value"] == first), None)
            budget = "–" if row["budget"] is None else budget_text(data["disturbance"], row["budget"])
            there = ("–", "–") if at is None else (
                f"{at['footprint_breaches']} ({at['footprint_breach_cp95_upper']:.2e})", f"{100 * at['success_rate']:.2f} %")
            magnitudes = " ".join(f"{p['value']:g}" for p in points)
            lines.append(f"| `{data['disturbance']}` | {row['label']} ({row['fidelity']}) | "
                         f"{magnitudes} | {data['episodes']:,} | {budget} | "
                         f"{_fmt(max(clean)) if clean else '–'} | {'none' if first is None else f'{first:g}'} | "
                         f"{there[0]} | {there[1]} |")
        png = path.parent / "envelope.png"
        if png.exists():
            figures.append(f"![{path.parent.name}]({_rel(png, doc_dir)})")
    sources = ", ".join(f"`{_rel(p, doc_dir)}`" for p in envelopes)
    return "\n".join([*lines, "", f"Sources: {sources}.", "", *figures])


def campaign_section(results: Path, doc_dir: Path, parity: Path | None = None) -> str:
    summaries = sorted(results.rglob("summary.json")) if results.is_dir() else []
    parts = []
    for path in summaries:
        if _in_sweep(path, results):
            continue
        data = json.loads(path.read_text())
        if "rows" not in data or "campaign" not in data:
            continue
        name = path.parent.relative_to(results.parent).as_posix()
        parts.append(f"### Campaign `{name}` (source: `{_rel(path, doc_dir)}`)\n\n{markdown_table(data)}\n")
        for png in sorted(path.parent.glob("*.png")):
            parts.append(f"![{png.stem}]({_rel(png, doc_dir)})")
        parts.append("")
    parities = sorted(results.rglob("parity.json")) if results.is_dir() else []
    if parity is not None:
        target = doc_dir / "deploy" / "parity.json"
        if parity.resolve() != target.resolve():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(parity, target)
        parities.append(target)
    for path in parities:
        parts.append(parity_table(json.loads(path.read_text()), path, doc_dir))
    if not parts:
        return f"No campaign results in `{_rel(results, doc_dir)}/` yet (run `marsnav verify`)."
    return "\n".join(parts)


def parity_table(data: dict[str, Any], path: Path, doc_dir: Path) -> str:
    speed = data["f3_speedup_vs_real_time"]
    lines = [
        f"### F3 (ROS 2 graph) against F2 (in-process physics) — `{_rel(path, doc_dir)}`\n",
        f"{data['episodes']} scenarios from seed {data['seed']}, policy `{Path(data['policy']).name}`, "
        f"filter `{_filter_text(data.get('config'))}`; F3 runs the three node processes over DDS with the sim node "
        "in lockstep on the MuJoCo world file.\n",
        _table([
            ("same events at F3 and F2", data["same_events"]),
            ("mismatching scenarios", data["event_mismatches"] or "none"),
            ("F3 events", data["f3_events"]), ("F2 events", data["f2_events"]),
            ("F3 contacts (rover–boulder)", data["f3_contacts"]), ("F2 contacts", data["f2_contacts"]),
            ("largest cycle-count difference", data["max_cycle_difference"]),
            ("F3 speed vs real time (median, min, max)",
             f"{speed['median']:.1f}×, {speed['min']:.1f}×, {speed['max']:.1f}×"),
        ]),
    ]
    return "\n".join(lines) + "\n"


def deployment_section(deploy: Path | None, doc_dir: Path) -> str:
    if deploy is None or not (deploy / "summary.json").is_file():
        return "No deployment yet: run `marsnav deploy --out DIR` and `marsnav report --deploy DIR`."
    target = doc_dir / "deploy"
    if deploy.resolve() != target.resolve():
        target.mkdir(parents=True, exist_ok=True)
        for name in DEPLOY_FILES:
            if (deploy / name).exists():
                shutil.copyfile(deploy / name, target / name)
    s = json.loads((target / "summary.json").read_text())
    parts = [
        f"One episode through the ROS graph ({s['fidelity']}), world `{Path(s['world']).name}`, "
        f"policy `{Path(s['policy']).name}`. Source: `{_rel(target / 'summary.json', doc_dir)}`.\n",
        _table([
            ("outcome", s["event"]), ("control cycles (1 Hz)", s["cycles"]),
            ("sim time (s)", s["sim_time_s"]), ("episode wall time (s)", s["episode_wall_time_s"]),
            ("speed vs real time", s["speedup_vs_real_time"]),
            ("rover–boulder contacts", len(s["contacts"])),
            ("smallest distance reference point → boulder edge (m)", s["min_clearance_m"]),
            ("cycles where the safety filter acted", s["filter_active_cycles"]),
            ("filter guarded radius (m)", s["filter"].get("guarded_radius_m")),
        ]),
        "",
        "![trajectory](deploy/trajectory.png)",
        "",
        "![orientation vs policy direction](deploy/orientation.png)",
        "",
        "![distance to the closest obstacle](deploy/obstacle_distance.png)",
        "",
    ]
    if (target / "rover.mp4").exists():
        parts.append("Video: [deploy/rover.mp4](deploy/rover.mp4). The TXT log: [deploy/rover_log.txt](deploy/rover_log.txt).")
    return "\n".join(parts)


def build_report(out: Path, models: Path, results: Path, deploy: Path | None,
                 parity: Path | None = None) -> Path:
    doc_dir = out.parent
    doc_dir.mkdir(parents=True, exist_ok=True)
    text = "\n".join([
        "# marsnav — final report",
        "",
        "_Generated by `marsnav report` from `models/`, `results/` and a `marsnav deploy` run; "
        "regenerate it instead of editing it._",
        "",
        "A rover on a 25 × 25 m Mars map reaches a 2 × 2 m target past six boulders: a PPO policy "
        "proposes a direction, a control-barrier-function QP filter corrects it minimally so the "
        "rover keeps its clearance, and a heading controller turns it into differential-drive "
        "commands (turn in place at ≤ 10°/s until aligned within 1°, then drive at ≤ 0.5 m/s). "
        "The architecture is in `docs/ARCHITECTURE.md`.",
        "",
        "## 1. Training methodology",
        "",
        training_section(models, doc_dir),
        "",
        "## 2. Campaign results at every fidelity",
        "",
        "F0: the assignment's kinematics; F1: deployment kinematics (turn, then drive); F2: MuJoCo "
        "physics built from the SDF world; F3: the ROS 2 graph as processes.",
        "",
        campaign_section(results, doc_dir, parity),
        "",
        "## 3. Under the deployment's errors: where the guarantee ends",
        "",
        "Each row sweeps one setting of the configuration's `disturbance` section (`marsnav stress`; "
        "the decision sees the measured pose, the judge the true one) and says up to which magnitude "
        "no episode's footprint touched a boulder, and where the first breach came, beside the "
        "error budget the filter's margin certifies (`filter.pose_error_m` for the pose errors; every "
        "dropout rate, since the decision holds the rover on a dropped pose).",
        "",
        envelope_section(results, doc_dir),
        "",
        "## 4. The ROS graph",
        "",
        "Three nodes of the ament_python package `marsnav_ros` (`ros_nodes/`); with Gazebo, "
        "`gazebo.launch.py` replaces `sim` by `gz sim` and `ros_gz_bridge`'s parameter_bridge. "
        "`motion_command` publishes a zero Twist on arrival, on non-finite or stale input (no "
        "fresh cycle within 2 periods) and on shutdown.",
        "",
        ros_graph_mermaid(),
        "",
        "## 5. Deployment",
        "",
        deployment_section(deploy, doc_dir),
        "",
    ])
    out.write_text(text)
    return out
