"""Run a campaign end to end: shards (incremental, resumable) → summary → table and plots."""

from __future__ import annotations

import functools
import json
import math
import os
import resource
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import marsnav
from marsnav.compose.factory import build_filter
from marsnav.env.config import quote
from marsnav.env.rules import Event
from marsnav.verification import store
from marsnav.verification.backends import MAX_WORKERS, Job, run_local, run_ray
from marsnav.verification.report import markdown_table
from marsnav.verification.shard import WORST_PREFIX, campaign_scenarios
from marsnav.verification.spec import Arrays, CampaignSpec, Row, Shard, ShardPlan, row_config
from marsnav.verification.summary import oracle_row, row_summary, worst_episodes

SUMMARY = "summary.json"
TABLE = "table.md"
RUNS = "runs.jsonl"


def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children (local workers; Ray
    workers are not children and are not counted). On a shared machine this, not the wall
    time, says what a campaign costs."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def filter_description(row: Row, spec: CampaignSpec) -> tuple[dict[str, Any] | None, str]:
    """The row's filter configuration (for the JSON) and its human label."""
    safety_filter = build_filter(row_config(row, spec.config))
    if safety_filter is None:
        return None, f"{row.policy.name}, no filter"
    info = dict(safety_filter.to_dict())
    radius = float(safety_filter.guarded_radius_m)
    info["guarded_radius_m"] = radius
    return info, f"{row.policy.name} + CBF ({row.filter_kind}, R = {radius:.2f} m)"


def filter_radii(spec: CampaignSpec) -> tuple[float, ...]:
    """Guarded radii of the campaign's filters: each gets its own oracle (the fastest any rover
    that keeps that filter's clearance can be)."""
    radii = set()
    for row in spec.rows:
        info, _ = filter_description(row, spec)
        if info is not None:
            radii.add(float(info["guarded_radius_m"]))
    return tuple(sorted(radii))


def campaign_shards(spec: CampaignSpec) -> ShardPlan:
    """Every shard of the campaign, including the oracles at the filters' radii (lazily)."""
    return spec.shards(filter_radii(spec))


def _shard_arrays(out_dir: Path, shards: Sequence[Shard], spec: CampaignSpec | None = None) -> list[Arrays]:
    parts = []
    for shard in sorted(shards, key=lambda s: s.lo):
        try:
            arrays = store.load_shard(out_dir, shard, spec)
        except store.ShardRejected as error:
            raise ValueError(f"shard {store.shard_path(out_dir, shard)} {error}; run the campaign "
                             "again with --resume to redo it") from None
        if arrays is None:
            raise ValueError(f"shard {store.shard_path(out_dir, shard)} is missing; run the campaign "
                             "again with --resume to redo it")
        parts.append(arrays)
    return parts


def load_row(out_dir: Path, shards: Sequence[Shard], spec: CampaignSpec | None = None) -> Arrays:
    """Concatenate the per-episode arrays of one row's (or the oracle's) shards in episode order
    (each shard checked, and with ``spec`` its campaign key too)."""
    parts = _shard_arrays(out_dir, shards, spec)
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]
            if not name.startswith(WORST_PREFIX)}


def worst_trajectories(spec: CampaignSpec, out_dir: Path, count: int) -> list[dict[str, Any]]:
    """The worst episodes' trajectories the shards kept: ``count`` in all, shared evenly between
    the rows (at least one each), ranked as :func:`worst_episodes` ranks them."""
    found = []
    shards = spec.shards()
    per_row = max(1, count // max(1, len(spec.rows)))
    for row in spec.rows[:count]:
        parts = _shard_arrays(out_dir, shards.of_row(row), spec)
        kept = {int(i): p[f"{WORST_PREFIX}trajectory_{j}"] for p in parts
                for j, i in enumerate(p[f"{WORST_PREFIX}index"])}
        arrays = {name: np.concatenate([p[name] for p in parts])
                  for name in ("event", "steps", "min_segment_clearance_m", "footprint_breach", "extra_contacts")
                  if name in parts[0]}
        candidates = np.array(sorted(kept), dtype=np.int64)
        picked = worst_episodes({k: v[candidates] for k, v in arrays.items()}, min(per_row, len(candidates)))
        for index in candidates[picked].tolist():
            scenario = campaign_scenarios(spec.seed, index, index + 1, spec.block_size, spec.config.env)[0]
            found.append({"row": row, "index": index, "scenario": scenario, "trajectory": kept[index],
                          "event": Event(int(arrays["event"][index])).label,
                          "steps": int(arrays["steps"][index]),
                          "clearance": float(arrays["min_segment_clearance_m"][index])})
    return found


def summarise(spec: CampaignSpec, out_dir: Path) -> dict[str, Any]:
    """The campaign's figures from its shard files (pure function of the files)."""
    shards = campaign_shards(spec)

    @functools.cache  # rows that guard the same radius share one oracle (10^6-episode shards)
    def oracle_at(radius: float | None) -> Arrays:
        if radius is not None and radius == spec.oracle_radius:
            radius = None
        return load_row(out_dir, shards.oracle(radius), spec)

    oracle = oracle_at(None)
    rows = []
    for row in spec.rows:
        info, label = filter_description(row, spec)
        arrays = load_row(out_dir, shards.of_row(row), spec)
        radius = None if info is None else float(info["guarded_radius_m"])
        filter_oracle = None if radius is None else oracle_at(radius)
        rows.append(row_summary(row, arrays, oracle, spec, info, label, filter_oracle, radius,
                                row_config(row, spec.config)))
    oracle_summary = oracle_row(oracle["oracle_length_m"], spec)
    for summary in (*rows, oracle_summary):
        # Every episode ends in exactly one outcome (the shards' codes are checked on reading):
        # a summary whose counts do not add up is a bug, never a result.
        if summary.episodes != spec.episodes or sum(summary.counts.values()) != spec.episodes:
            raise RuntimeError(f"row {summary.key}: counts {summary.counts} over "
                               f"{summary.episodes} episodes do not add up to the campaign's "
                               f"{spec.episodes}")
    return {
        "marsnav_version": marsnav.__version__,
        "campaign": spec.to_dict(),
        "rows": [row.to_dict() for row in rows],
        "oracle": oracle_summary.to_dict(),
    }


def print_warning(message: str) -> None:
    """The default ``warn`` of :func:`run_campaign`: one line on stderr."""
    print(f"marsnav verify: warning: {message}", file=sys.stderr, flush=True)


def _finished(out_dir: Path, shard: Shard, spec: CampaignSpec, warn: Callable[[str], None]) -> bool:
    """Whether ``shard`` is stored and passes its check; a refused file is set aside (warned)."""
    try:
        return store.load_shard(out_dir, shard, spec) is not None
    except store.ShardRejected as error:
        moved = store.reject(out_dir, shard)
        warn(f"shard {store.shard_path(out_dir, shard)} {error}; it is redone (the file is kept as {moved})")
        return False


RUN_FIELDS = ("wall_time_s", "cpu_time_s", "shards_run", "shards_total")
"""The numbers every ``runs.jsonl`` entry must hold to be counted (the totals add them up)."""


def append_run(path: Path, entry: dict[str, Any]) -> None:
    """Append one JSON line to ``runs.jsonl``, after a newline if a crash cut the last one short
    (so that this entry does not merge with the broken line)."""
    with open(path, "a+b") as handle:
        handle.seek(0, 2)
        if handle.tell() > 0:
            handle.seek(-1, 2)
            if handle.read(1) != b"\n":
                handle.write(b"\n")
        handle.write((json.dumps(entry) + "\n").encode("utf-8"))


def read_runs(path: Path, warn: Callable[[str], None]) -> list[dict[str, Any]]:
    """The readable entries of ``runs.jsonl``; each line that is not one is skipped with a warning
    (a garbage line must not stop a campaign from finishing)."""
    entries = []
    raw = path.read_bytes().split(b"\n") if path.is_file() else []
    for number, line in enumerate(raw, start=1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line.decode("utf-8"))
            ok = isinstance(entry, dict) and all(
                isinstance(entry.get(k), (int, float)) and not isinstance(entry.get(k), bool)
                and math.isfinite(entry[k]) for k in RUN_FIELDS)
        except (UnicodeDecodeError, json.JSONDecodeError):
            ok = False
        if not ok:
            warn(f"{path}:{number} is not a run record; skipped (the shards, not this log, hold the results)")
            continue
        entries.append(entry)
    return entries


def run_campaign(spec: CampaignSpec, out_dir: str | Path, *, resume: bool = False, workers: int = 1,
                 ray_address: str | None = None, use_ray: bool = False, progress: bool = True,
                 plots: bool = True, worst: int = 12,
                 on_shard: Callable[[Shard], None] | None = None,
                 warn: Callable[[str], None] = print_warning) -> dict[str, Any]:
    """Run (or resume) a campaign in ``out_dir`` and write ``summary.json``, ``table.md``, plots.

    Args:
        spec: what to run.
        out_dir: the campaign directory (see :mod:`marsnav.verification.store`).
        resume: continue a campaign already in ``out_dir`` (finished shards are kept).
        workers: local processes (1 = this process), or Ray CPUs when starting a local Ray.
        use_ray / ray_address: run the shards on Ray (``ray_address`` None or ``"local"`` starts a
            private instance, ``"auto"`` joins the running cluster, else a cluster address).
        progress: show a tqdm bar (episodes done).
        plots: draw the figures (matplotlib, Agg).
        worst: trajectories in the worst-episodes grid (one per row, at most this many).
        on_shard: called after each shard file is written (progress hooks, tests).
        warn: receives one line per stored file that is not trusted as it is: a shard that is
            refused and redone, a line of ``runs.jsonl`` that cannot be read and is skipped.

    Returns:
        the summary dictionary (also in ``summary.json``); ``summary["run"]`` holds the only
        figures that vary between identical runs: this invocation's wall and CPU time (shard
        execution, not plotting), backend, and every earlier invocation on ``out_dir``.
    """
    if not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers must be an integer from 1 to {MAX_WORKERS}, got {quote(workers)}")
    out = Path(out_dir)
    # Describe every row up front: a missing filter or model fails before any work is done.
    for row in spec.rows:
        filter_description(row, spec)
    store.prepare(out, spec, resume)
    all_shards = campaign_shards(spec)
    # At most MAX_SHARDS shards (CampaignSpec): the list of what is left is bounded; the jobs are
    # built as the backend takes them.
    todo = [s for s in all_shards if not _finished(out, s, spec, warn)]
    jobs: Iterator[Job] = ((s, spec.seed, spec.block_size, spec.config, spec.oracle_radius) for s in todo)
    started = time.perf_counter()
    cpu_started = _cpu_seconds()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(s.size for s in todo), unit="ep", desc=f"campaign {out.name}",
                   smoothing=0.05, dynamic_ncols=True)
    runner = run_ray(jobs, ray_address, workers) if use_ray else run_local(jobs, workers)
    done = 0
    backend = ("ray " + (ray_address or "local")) if use_ray else f"local x{workers}"

    def record(interrupted: bool) -> dict[str, Any]:
        """Append this invocation to ``runs.jsonl`` (a resumed campaign has several)."""
        entry = {"wall_time_s": time.perf_counter() - started, "cpu_time_s": _cpu_seconds() - cpu_started,
                 "shards_run": done, "shards_total": len(all_shards), "resumed": resume,
                 "interrupted": interrupted, "backend": backend}
        append_run(out / RUNS, entry)
        return entry

    try:
        for shard, arrays in runner:
            try:
                store.check_arrays(shard, arrays)
            except store.ShardRejected as error:  # never store a result the reader would refuse
                raise RuntimeError(f"shard {shard.key} computed in this run {error}") from None
            store.write_shard(out, shard, arrays, spec)
            done += 1
            if bar is not None:
                bar.update(shard.size)
            if on_shard is not None:
                on_shard(shard)
    except BaseException:
        runner.close()
        record(interrupted=True)
        raise
    finally:
        runner.close()
        if bar is not None:
            bar.close()
    this_run = record(interrupted=False)
    summary = summarise(spec, out)
    history = read_runs(out / RUNS, warn)
    summary["run"] = {**this_run, "invocations": history,
                      "total_wall_time_s": sum(h["wall_time_s"] for h in history),
                      "total_cpu_time_s": sum(h["cpu_time_s"] for h in history)}
    _write_atomic(out / SUMMARY, json.dumps(summary, indent=2) + "\n")
    _write_atomic(out / TABLE, markdown_table(summary) + "\n")
    if plots:
        from marsnav.verification.plots import write_plots

        write_plots(spec, summary, _plot_data(spec, out), worst_trajectories(spec, out, worst) if worst else [],
                    out)
    return summary


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so that an interruption leaves the
    previous file or the new one, never half of either."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _plot_data(spec: CampaignSpec, out_dir: Path) -> list[tuple[Row, Arrays]]:
    """Each row's per-episode arrays, with ``oracle_time_s`` added, for the figures."""
    shards = spec.shards()
    oracle = load_row(out_dir, shards.oracle(), spec)["oracle_length_m"]
    data = []
    for row in spec.rows:
        arrays = load_row(out_dir, shards.of_row(row), spec)
        arrays["oracle_time_s"] = oracle / spec.config.env.speed_m_s
        data.append((row, arrays))
    return data
