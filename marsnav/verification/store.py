"""Campaign files: the manifest and one ``.npz`` per finished shard, written atomically.

Layout of a campaign directory::

    campaign.json            the exact CampaignSpec (compared on --resume)
    shards/<shard key>.npz   per-episode arrays of one shard (incremental results)
    summary.json, table.md, *.png   written at the end

A shard file appears only once complete (write to a temporary name, then ``os.replace``), so a
campaign killed at any moment leaves only whole shards behind and ``--resume`` redoes the rest.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from marsnav.verification.spec import Arrays, CampaignSpec, Shard

MANIFEST = "campaign.json"
SHARD_DIR = "shards"


def shard_path(out_dir: Path, shard: Shard) -> Path:
    return out_dir / SHARD_DIR / f"{shard.key}.npz"


def write_shard(out_dir: Path, shard: Shard, arrays: Arrays) -> Path:
    """Write a shard's arrays atomically; returns the file."""
    path = shard_path(out_dir, shard)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{shard.key}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_shard(out_dir: Path, shard: Shard) -> Arrays | None:
    """A finished shard's arrays, or None when it is missing or unreadable (then it is redone)."""
    path = shard_path(out_dir, shard)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception:  # truncated by a crash of the file system, not by us: redo the shard
        return None
    if any(a.shape[:1] != (shard.size,) for name, a in arrays.items() if not name.startswith("worst_")):
        return None
    return arrays


def prepare(out_dir: Path, spec: CampaignSpec, resume: bool) -> None:
    """Create the campaign directory, or check that ``--resume`` continues the same campaign.

    Raises:
        ValueError: the directory holds another campaign, or holds this one without ``resume``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = out_dir / MANIFEST
    wanted = spec.to_dict()
    if manifest.is_file():
        try:
            existing: dict[str, Any] = json.loads(manifest.read_text(encoding="utf-8"))
        except json.JSONDecodeError as error:
            raise ValueError(f"{manifest} is not valid JSON ({error}); remove it or use another --out") from error
        if existing != wanted:
            differ = sorted(k for k in set(existing) | set(wanted) if existing.get(k) != wanted.get(k))
            raise ValueError(f"{out_dir} holds a different campaign (differs in {differ}); use "
                             "another --out, or the same options to resume it")
        started = any((out_dir / SHARD_DIR).glob("*.npz"))
        if not resume and started:
            raise ValueError(f"{out_dir} already holds this campaign; pass --resume to continue it "
                             "(finished shards are kept) or choose another --out")
        return
    if resume and (out_dir / SHARD_DIR).is_dir():
        raise ValueError(f"{out_dir} has shards but no {MANIFEST}; cannot tell what they belong to")
    manifest.write_text(json.dumps(wanted, indent=2, sort_keys=True) + "\n", encoding="utf-8")
