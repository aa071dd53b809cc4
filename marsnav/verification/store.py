"""Campaign files: the manifest and one ``.npz`` per finished shard, written atomically and
trusted only once checked.

Layout of a campaign directory::

    campaign.json            the exact CampaignSpec (compared on --resume)
    shards/<shard key>.npz   per-episode arrays of one shard (incremental results)
    shards/rejected/         shard files that failed their check (kept, never counted)
    summary.json, table.md, *.png   written at the end

A shard file appears only once complete (write to a temporary name, then ``os.replace``), so a
campaign killed at any moment leaves only whole shards behind and ``--resume`` redoes the rest.

**No shard is counted blindly.** Each file records its campaign key (:func:`shard_key`: the
seed, the block size, the episode range, the scenario rules, the code that computed it (the
package version and :func:`source_sha256` of the sources that shape its numbers) and, for a row,
the policy's name and SHA-256, fidelity, filter kind and the exact configuration it ran with; for
an oracle shard its radius). On reading, :func:`load_shard` refuses a file whose key differs (a
shard copied from a campaign with another seed, or computed before the code changed), that
cannot be read, lacks an array, has an array of the wrong length or type, holds an event code
that is not an outcome, or worst-episode records that do not fit the shard. A refused file is
moved to ``shards/rejected/`` and the shard is run again.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.resources
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

import marsnav
from marsnav.env.config import quote
from marsnav.env.rules import Event
from marsnav.verification.shard import EPISODE_FIELDS, ORACLE_FIELDS, WORST_PREFIX
from marsnav.verification.spec import Arrays, CampaignSpec, Shard, row_config

MANIFEST = "campaign.json"
SHARD_DIR = "shards"
REJECTED_DIR = "rejected"
KEY_ARRAY = "campaign_key"
"""The array (a 0-d string: canonical JSON) holding a shard file's :func:`shard_key`."""
SHARD_FORMAT = "marsnav-shard/1"
EXTRA_PREFIX = "extra_"
OUTCOME_CODES = frozenset(int(e) for e in Event if e != Event.NONE)
"""Event codes an episode can end with (every stored episode has ended)."""


PACKAGE_DIR = Path(str(importlib.resources.files("marsnav"))).resolve()
"""The installed package whose sources :func:`source_sha256` reads (the code that runs)."""
ROLLOUT_ROOTS = ("marsnav.verification.shard",)
"""Where a row shard's code starts: :func:`rollout_sources` follows its imports from there."""
ORACLE_ROOTS = ("marsnav.verification.oracle", "marsnav.env.scenario")
"""What an oracle shard runs beside the shard module itself: the oracle and the scenarios."""
ORACLE_FILES = ("verification/shard.py",)
"""Files an oracle shard's numbers depend on whose imports are not its own (the shard module
dispatches to the oracle; its other imports serve the rows)."""
NATIVE_SOURCES: dict[str, tuple[str, ...]] = {
    "marsnav.sim.dart": ("../native/dart_plant/src", "../native/dart_plant/include",
                         "../native/dart_plant/CMakeLists.txt"),
}
"""Native code a module loads, as paths relative to the package: the DART plant's library
(``libmarsnav_dart.so``, built from these by ``make dart``). Hashed where they exist (a source
checkout); an installed package ships none."""
SOURCE_SUFFIXES = (".py", ".c", ".cc", ".cpp", ".h", ".hpp")
"""The files of a source folder that are hashed (explicitly named files are hashed whatever
their name, e.g. ``CMakeLists.txt``)."""


def _module_file(package_dir: Path, name: str) -> Path | None:
    """The file of module ``name`` (``marsnav.sim.plant``) in ``package_dir``, or None when it is
    not a module of the package (a third-party module, or a name imported from a module)."""
    parts = name.split(".")
    if parts[0] != "marsnav":
        return None
    base = package_dir.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return base.with_suffix(".py") if base.with_suffix(".py").is_file() else None


def _imports(path: Path, name: str) -> set[str]:
    """Every module name ``path`` (module ``name``) may import: ``import`` and ``from … import``
    statements anywhere in it (functions' lazy imports included; relative ones resolved), and
    ``import_module`` calls with a literal name. (A computed name, as ``marsnav.sim``'s lazy
    attributes use, is not followed: no row reaches those; tests/test_verification.py checks the
    list against the modules real rollouts import.)"""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([node.module] if node.module else [])])
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)  # a name may be a module
        elif isinstance(node, ast.Call) and node.args and (
                getattr(node.func, "id", None) == "import_module" or getattr(node.func, "attr", None) == "import_module"):
            target = node.args[0]
            if isinstance(target, ast.Constant) and isinstance(target.value, str):
                found.add(target.value)
    return found


@functools.cache
def import_closure(roots: tuple[str, ...], package_dir: Path = PACKAGE_DIR,
                   follow_packages: bool = True) -> tuple[str, ...]:
    """The package's files the modules ``roots`` run: each root, every module of the package they
    import, transitively, and the ``__init__.py`` of every package on the way (which runs first).
    With ``follow_packages`` the imports of those ``__init__`` files are followed too (every
    module the process imports); without, they are hashed but not followed (a package re-exports
    names; a module that uses one imports it itself, and that is followed). Native sources the
    modules load (:data:`NATIVE_SOURCES`) are added where they exist. Paths relative to
    ``package_dir``."""
    files: set[Path] = set()
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = _module_file(package_dir, name)
        if path is None:
            continue
        files.add(path)
        parts = name.split(".")
        for i in range(1, len(parts)):  # the packages on the way run their __init__ first
            package = ".".join(parts[:i])
            parent = _module_file(package_dir, package)
            if parent is not None:
                files.add(parent)
                if follow_packages:
                    todo.append(package)
        todo += sorted(_imports(path, name))
    relative = {os.path.relpath(f, package_dir) for f in files}
    for module, native in NATIVE_SOURCES.items():
        if module in seen and _module_file(package_dir, module) is not None:
            relative.update(n for n in native if (package_dir / n).exists())
    return tuple(sorted(p.replace(os.sep, "/") for p in relative))


def rollout_sources(package_dir: Path = PACKAGE_DIR) -> tuple[str, ...]:
    """The sources whose code shapes a row shard's numbers: everything the shard module runs
    (:func:`import_closure` of :data:`ROLLOUT_ROOTS`, packages followed: rules and scenarios, the
    closed loop, filter, controller, configuration, policy loader, the world writer, the rover,
    the physics and its native plant). Derived from the imports, so it cannot fall behind the
    code (tests/test_verification.py checks it covers every module real rollouts import); what
    no row imports (plots, tables, the command line) is left out, so changing it redoes nothing."""
    return import_closure(ROLLOUT_ROOTS, package_dir, follow_packages=True)


def oracle_sources(package_dir: Path = PACKAGE_DIR) -> tuple[str, ...]:
    """The same for an oracle shard: the oracle, the scenarios and the shard module itself. The
    packages' ``__init__`` files on the way are hashed but not followed: what they import serves
    the rows (``marsnav.verification`` imports the campaign's specs, and through them the filter),
    and an oracle shard computes shortest paths with numpy and SciPy only."""
    return tuple(sorted({*import_closure(ORACLE_ROOTS, package_dir, follow_packages=False), *ORACLE_FILES}))


def __getattr__(name: str) -> tuple[str, ...]:
    """``ROLLOUT_SOURCES`` and ``ORACLE_SOURCES``: the installed package's lists, derived on first
    use (parsing the package takes a tenth of a second, which importing this module need not)."""
    if name == "ROLLOUT_SOURCES":
        return rollout_sources()
    if name == "ORACLE_SOURCES":
        return oracle_sources()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@functools.cache
def source_sha256(sources: tuple[str, ...], package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 over the files of ``sources`` (paths relative to ``package_dir``; a folder stands
    for its files ending in :data:`SOURCE_SUFFIXES`), in path order: each file's relative path,
    length and bytes. Computed once per process and sources."""
    files: set[Path] = set()
    for source in sources:
        path = package_dir / source
        if path.is_dir():
            files.update(f for f in path.rglob("*") if f.is_file() and f.suffix in SOURCE_SUFFIXES
                         and "__pycache__" not in f.parts)
        elif path.is_file():
            files.add(path)
        else:
            raise FileNotFoundError(f"{path} (a source the campaign key hashes) does not exist; "
                                    "reinstall marsnav")

    def name(path: Path) -> str:
        return os.path.relpath(path, package_dir).replace(os.sep, "/")

    digest = hashlib.sha256()
    for path in sorted(files, key=name):
        data = path.read_bytes()
        digest.update(name(path).encode("utf-8") + b"\0")
        digest.update(len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


class ShardRejected(ValueError):
    """A shard file that is not this campaign's shard or is not whole; the message says why."""


def shard_path(out_dir: Path, shard: Shard) -> Path:
    """``out_dir/shards/<shard key>.npz``; ``ValueError`` for a key that is not one plain file name
    (policy names are checked where they are made, :func:`~marsnav.verification.spec.check_policy_name`;
    this keeps every path the store writes inside the campaign folder whatever made the key)."""
    name = f"{shard.key}.npz"
    if name.startswith(".") or any(c in name for c in ("/", "\\", "\0")) or Path(name).name != name:
        raise ValueError(f"shard key {quote(shard.key)} is not a plain file name: it would leave "
                         f"{out_dir / SHARD_DIR}")
    return out_dir / SHARD_DIR / name


def shard_key(spec: CampaignSpec, shard: Shard) -> dict[str, Any]:
    """Everything a shard's numbers depend on, as JSON: what a stored shard must match."""
    sources = oracle_sources() if shard.row is None else rollout_sources()
    key: dict[str, Any] = {"format": SHARD_FORMAT, "seed": spec.seed, "block_size": spec.block_size,
                           "lo": shard.lo, "hi": shard.hi, "scenario_rules": spec.config.to_dict()["env"],
                           "code": {"marsnav_version": marsnav.__version__,
                                    "sources_sha256": source_sha256(sources)}}
    if shard.row is None:
        key["oracle_radius_m"] = (spec.oracle_radius if shard.oracle_radius_m is None
                                  else shard.oracle_radius_m)
        return key
    row = shard.row
    key.update(row=row.key, policy=row.policy.name, policy_sha256=row.policy.sha256,
               fidelity=row.fidelity, filter=row.filter_kind,
               config=row_config(row, spec.config).to_dict())
    return key


def _canonical(key: dict[str, Any]) -> str:
    return json.dumps(key, sort_keys=True, separators=(",", ":"))


def write_shard(out_dir: Path, shard: Shard, arrays: Arrays, spec: CampaignSpec | None = None) -> Path:
    """Write a shard's arrays (with its campaign key when ``spec`` is given) atomically; returns
    the file."""
    path = shard_path(out_dir, shard)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = dict(arrays)
    if spec is not None:
        payload[KEY_ARRAY] = np.array(_canonical(shard_key(spec, shard)))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{shard.key}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **payload)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def check_arrays(shard: Shard, arrays: Arrays) -> None:
    """:class:`ShardRejected` unless ``arrays`` are a whole result of ``shard``: every array it
    needs, one value per episode, outcome codes only, worst-episode records inside the shard."""
    n = shard.size
    required = ORACLE_FIELDS if shard.row is None else (*EPISODE_FIELDS, f"{WORST_PREFIX}index")
    missing = sorted(set(required) - set(arrays))
    if missing:
        raise ShardRejected(f"lacks the arrays {missing}")
    per_episode = [name for name in arrays if name in required and not name.startswith(WORST_PREFIX)]
    per_episode += [name for name in arrays if name.startswith(EXTRA_PREFIX) and shard.row is not None]
    worst = [name for name in arrays if name.startswith(WORST_PREFIX)] if shard.row is not None else []
    unknown = sorted(set(arrays) - set(per_episode) - set(worst))
    if unknown:
        raise ShardRejected(f"holds arrays this shard kind does not have: {unknown}")
    for name in per_episode:
        array = arrays[name]
        if array.shape != (n,) or array.dtype.kind not in "biuf":
            raise ShardRejected(f"array {quote(name)} is {array.dtype} of shape {array.shape}, expected "
                                f"{n} numbers (episodes {shard.lo}..{shard.hi - 1})")
        if np.any(np.isnan(array)):
            raise ShardRejected(f"array {quote(name)} holds NaN")
    if shard.row is None:
        if np.any(arrays["oracle_length_m"] < 0):
            raise ShardRejected("oracle_length_m holds negative lengths")
        return
    event = arrays["event"]
    if event.dtype.kind == "f" and np.any(event != np.round(event)):
        raise ShardRejected("event codes must be integers")
    unknown_codes = sorted(set(np.unique(event).astype(np.int64).tolist()) - OUTCOME_CODES)
    if unknown_codes:
        raise ShardRejected(f"holds unknown event codes {unknown_codes} (outcomes are "
                            f"{sorted(OUTCOME_CODES)})")
    for name in ("steps", "time_s", "interventions", "path_length_m"):
        if np.any(arrays[name] < 0) or not np.all(np.isfinite(arrays[name])):
            raise ShardRejected(f"array {quote(name)} holds negative or non-finite values")
    index = arrays[f"{WORST_PREFIX}index"]
    if index.ndim != 1 or index.dtype.kind not in "iu" or len(index) > n or np.any(
            (index < shard.lo) | (index >= shard.hi)):
        raise ShardRejected(f"worst_index {index.tolist()} does not name episodes of "
                            f"{shard.lo}..{shard.hi - 1}")
    expected = {f"{WORST_PREFIX}index"} | {f"{WORST_PREFIX}trajectory_{j}" for j in range(len(index))}
    if set(worst) != expected:
        raise ShardRejected(f"worst-episode arrays {sorted(worst)} do not match its {len(index)} "
                            "worst episodes")
    for j in range(len(index)):
        trajectory = arrays[f"{WORST_PREFIX}trajectory_{j}"]
        if trajectory.ndim != 2 or trajectory.shape[1:] != (2,) or trajectory.dtype.kind != "f":
            raise ShardRejected(f"worst_trajectory_{j} has shape {trajectory.shape}, expected (steps + 1, 2)")


def _key_difference(found: Any, wanted: dict[str, Any]) -> list[str]:
    if not isinstance(found, dict):
        return ["everything"]
    differ = []
    for name in sorted(set(found) | set(wanted)):
        if found.get(name) != wanted.get(name):
            a, b = found.get(name), wanted.get(name)
            if isinstance(a, dict) and isinstance(b, dict):
                differ += [f"{name}.{sub}" for sub in _key_difference(a, b)]
            else:
                differ.append(name)
    return differ


def load_shard(out_dir: Path, shard: Shard, spec: CampaignSpec | None = None) -> Arrays | None:
    """A stored shard's arrays once checked (with ``spec``: also its campaign key); None when
    there is no file. Raises :class:`ShardRejected` saying what is wrong with the file."""
    path = shard_path(out_dir, shard)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception as error:  # noqa: BLE001 - truncated, not a zip, pickled arrays, CRC errors, ...
        raise ShardRejected(f"cannot be read ({type(error).__name__}: {error})") from None
    stored = arrays.pop(KEY_ARRAY, None)
    if spec is not None:
        if stored is None or stored.shape != () or stored.dtype.kind != "U":
            raise ShardRejected("records no campaign key (it was not written by this version of "
                                "`marsnav verify`)")
        try:
            found = json.loads(str(stored))
        except json.JSONDecodeError:
            raise ShardRejected("its campaign key is not valid JSON") from None
        wanted = json.loads(_canonical(shard_key(spec, shard)))
        if found != wanted:
            differ = _key_difference(found, wanted)
            if all(name == "code" or name.startswith("code.") for name in differ):
                raise ShardRejected(f"was computed by another version of marsnav (its key differs in "
                                    f"{', '.join(differ)})")
            raise ShardRejected(f"belongs to another campaign (its key differs in {', '.join(differ)})")
    check_arrays(shard, arrays)
    return arrays


def reject(out_dir: Path, shard: Shard) -> Path:
    """Move a refused shard file to ``shards/rejected/`` (kept for inspection, never counted);
    returns its new path."""
    path = shard_path(out_dir, shard)
    folder = path.parent / REJECTED_DIR
    folder.mkdir(exist_ok=True)
    for n in range(1, 10_000):
        target = folder / f"{path.stem}.{n}.npz"
        if not target.exists():
            os.replace(path, target)
            return target
    raise OSError(f"{folder} holds too many rejected copies of {path.name}; clean it up")


def prepare(out_dir: Path, spec: CampaignSpec, resume: bool) -> None:
    """Create the campaign directory, or check that ``--resume`` continues the same campaign.

    Raises:
        ValueError: the directory holds another campaign, or holds this one without ``resume``.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"{out_dir} is a file, not a campaign folder; choose another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = out_dir / MANIFEST
    wanted = spec.to_dict()
    if manifest.is_file():
        try:
            existing: dict[str, Any] = json.loads(manifest.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ValueError(f"{manifest} is not valid JSON ({error}); remove it or use another --out") from None
        if existing != wanted:
            keys = set(existing) | set(wanted) if isinstance(existing, dict) else set(wanted)
            differ = sorted(k for k in keys if not isinstance(existing, dict) or existing.get(k) != wanted.get(k))
            raise ValueError(f"{out_dir} holds a different campaign (differs in {differ}); use "
                             "another --out, or the same options to resume it")
        started = any((out_dir / SHARD_DIR).glob("*.npz"))
        if not resume and started:
            raise ValueError(f"{out_dir} already holds this campaign; pass --resume to continue it "
                             "(finished shards are kept) or choose another --out")
        return
    if resume and any((out_dir / SHARD_DIR).glob("*.npz")):
        raise ValueError(f"{out_dir} has shards but no {MANIFEST}; cannot tell what they belong to")
    manifest.write_text(json.dumps(wanted, indent=2, sort_keys=True) + "\n", encoding="utf-8")
