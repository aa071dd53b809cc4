"""The per-step TXT log of the deployed rover (the assignment's deliverable, §7).

One line per 1 Hz control cycle, whitespace separated, with a ``#`` header that names every
column with its unit. A cycle the node could not run (no fresh pose or obstacle data) is a row
too, flagged ``stale = 1``, never a gap. Lines are flushed as they are written: if the node is
killed mid-episode the log up to the last completed cycle is on disk. Logs written before the
``stale`` column existed (15 columns) read back with ``stale = 0``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np

from marsnav.env.config import clip, quote
from marsnav.system.reading import file_kind


@dataclass(frozen=True)
class StepRecord:
    """One control cycle. The field order is the column order of the TXT log."""

    time_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    policy_dx: float
    policy_dy: float
    filtered_vx_m_s: float
    filtered_vy_m_s: float
    obstacle_dx: float
    obstacle_dy: float
    obstacle_distance_m: float
    target_distance_m: float
    linear_m_s: float
    angular_rad_s: float
    filter_active: float
    stale: float = 0.0

    @classmethod
    def of_cycle(cls, time_s: float, position: np.ndarray, yaw_rad: float, direction: np.ndarray,
                 velocity: np.ndarray, obstacle_direction: np.ndarray, obstacle_distance_m: float,
                 target: np.ndarray, linear_m_s: float, angular_rad_s: float, filter_active: bool) -> StepRecord:
        """The log line of one control cycle from what the cycle saw and decided (``(2,)`` arrays)."""
        return cls(time_s=float(time_s), x_m=float(position[0]), y_m=float(position[1]),
                   yaw_rad=float(yaw_rad), policy_dx=float(direction[0]), policy_dy=float(direction[1]),
                   filtered_vx_m_s=float(velocity[0]), filtered_vy_m_s=float(velocity[1]),
                   obstacle_dx=float(obstacle_direction[0]), obstacle_dy=float(obstacle_direction[1]),
                   obstacle_distance_m=float(obstacle_distance_m),
                   target_distance_m=float(np.hypot(*(np.asarray(position) - np.asarray(target)))),
                   linear_m_s=float(linear_m_s), angular_rad_s=float(angular_rad_s),
                   filter_active=float(filter_active))


    @classmethod
    def of_stale(cls, time_s: float, position: np.ndarray, yaw_rad: float, obstacle_direction: np.ndarray,
                 obstacle_distance_m: float, target: np.ndarray) -> StepRecord:
        """The flagged row of a cycle without fresh input: the last known pose and obstacle
        data, no decision (policy and filtered velocity NaN), no command (zero)."""
        nan = math.nan
        row = cls.of_cycle(time_s, position, yaw_rad, np.array([nan, nan]), np.array([nan, nan]),
                           obstacle_direction, obstacle_distance_m, target, 0.0, 0.0, False)
        return dataclasses.replace(row, stale=1.0)


COLUMNS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(StepRecord))
LEGACY_COLUMNS: tuple[str, ...] = COLUMNS[:-1]
"""The columns of logs written before ``stale`` existed."""

# Why each column is there (written into the header so that the file explains itself).
UNITS: dict[str, str] = {
    "time_s": "s, time (sim time when use_sim_time)",
    "x_m": "m, rover reference point x",
    "y_m": "m, rover reference point y",
    "yaw_rad": "rad, rover heading",
    "policy_dx": "1, policy output direction x (unit vector)",
    "policy_dy": "1, policy output direction y (unit vector)",
    "filtered_vx_m_s": "m/s, safety-filtered velocity x",
    "filtered_vy_m_s": "m/s, safety-filtered velocity y",
    "obstacle_dx": "1, unit direction to the closest boulder centre x",
    "obstacle_dy": "1, unit direction to the closest boulder centre y",
    "obstacle_distance_m": "m, distance from the reference point to the closest boulder edge",
    "target_distance_m": "m, distance from the reference point to the target centre",
    "linear_m_s": "m/s, commanded linear velocity",
    "angular_rad_s": "rad/s, commanded angular velocity",
    "filter_active": "0/1, 1 when the safety filter changed the policy's velocity",
    "stale": "0/1, 1 for a cycle without fresh pose or obstacle data (no decision, no command)",
}

HEADER_PREFIX = "#"


def _header() -> str:
    lines = ["# marsnav rover log: one line per 1 Hz control cycle, whitespace separated",
             "# columns (name: unit, meaning):"]
    lines += [f"#   {i + 1:2d} {name}: {UNITS[name]}" for i, name in enumerate(COLUMNS)]
    lines.append("# " + " ".join(COLUMNS))
    return "\n".join(lines) + "\n"


def format_record(record: StepRecord) -> str:
    """One log line; shortest round-trip float text (``repr``) so a log reads back bit-exact."""
    return " ".join(repr(float(getattr(record, name))) for name in COLUMNS) + "\n"


class RoverLogWriter:
    """Writes :class:`StepRecord` lines to a TXT file, flushing every line.

    Use as a context manager, or call :meth:`close`. The parent directory is created.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] | None = open(self.path, "w", encoding="utf-8")  # noqa: SIM115
        self._file.write(_header())
        self._file.flush()
        self.count = 0

    def write(self, record: StepRecord) -> None:
        if self._file is None:
            raise ValueError(f"rover log {self.path} is closed")
        self._file.write(format_record(record))
        # flush + fsync is too slow at campaign scale; flush hands the line to the OS, which
        # survives the process being killed (what the fault tests do).
        self._file.flush()
        self.count += 1

    def note(self, text: str) -> None:
        """A ``#`` line (skipped by :func:`read_log`): an event between rows, e.g. a clock reset."""
        if self._file is None:
            raise ValueError(f"rover log {self.path} is closed")
        self._file.write(f"# {' '.join(text.splitlines())}\n")
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    @property
    def closed(self) -> bool:
        return self._file is None

    def __enter__(self) -> RoverLogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


MAX_LINE_BYTES = 64 * 1024
"""The longest line a log may have (a row is about 300 bytes, a ``#`` note a line of text): a
longer one is not a log row, and reading it whole could hold a file's every byte at once."""


def read_log(path: str | os.PathLike[str]) -> list[StepRecord]:
    """Read a rover log back; raises ``ValueError`` naming the file and line of a bad row.

    Blank lines and ``#`` lines are skipped. ``nan`` and ``inf`` are accepted as values (a log
    records what happened), anything else that is not a number is an error, and so is a line
    that is not UTF-8 text or longer than :data:`MAX_LINE_BYTES`. A path that is not a regular
    file is called what it is (a FIFO is never opened: it would block).
    """
    path = Path(path)
    shown = clip(str(path))
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"rover log not found: {shown}") from None
    except OSError as error:
        raise OSError(f"rover log {shown} cannot be read ({error.strerror or error})") from None
    kind = file_kind(info.st_mode)
    if kind is not None:
        raise ValueError(f"rover log {shown} is {kind}; give the TXT log motion_command wrote")
    records: list[StepRecord] = []
    with open(path, "rb") as handle:
        number = 0
        while raw := handle.readline(MAX_LINE_BYTES + 1):
            number += 1
            if len(raw) > MAX_LINE_BYTES:
                raise ValueError(f"{shown}:{number}: the line is longer than {MAX_LINE_BYTES} bytes; "
                                 "this is not a rover log")
            try:
                text = raw.decode("utf-8").strip()
            except UnicodeDecodeError:
                raise ValueError(f"{shown}:{number}: not UTF-8 text; this is not a rover log") from None
            if not text or text.startswith(HEADER_PREFIX):
                continue
            fields = text.split()
            if len(fields) not in (len(COLUMNS), len(LEGACY_COLUMNS)):
                raise ValueError(f"{shown}:{number}: expected {len(COLUMNS)} columns "
                                 f"({' '.join(COLUMNS)}), got {len(fields)}: {quote(text)}")
            try:
                values = [float(v) for v in fields]
            except ValueError:
                bad = next(v for v in fields if not _is_float(v))
                column = COLUMNS[fields.index(bad)]
                raise ValueError(f"{shown}:{number}: column {column} is not a number: "
                                 f"{quote(bad)}") from None
            records.append(StepRecord(*values))
    return records


def drop_partial_row(path: str | os.PathLike[str]) -> bool:
    """Cut a last line without its newline off the log at ``path`` (a row cut short: the
    writing process was killed while writing it), so that the rows before it read back; True
    when one was cut. Only for a log nobody writes any more. A missing file is left alone."""
    path = Path(path)
    try:
        with open(path, "rb+") as handle:
            data = handle.read()
            if not data or data.endswith(b"\n"):
                return False
            handle.truncate(data.rfind(b"\n") + 1)
            return True
    except FileNotFoundError:
        return False


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def as_arrays(records: list[StepRecord]) -> dict[str, np.ndarray]:
    """Column name -> float64 array (empty arrays for an empty log)."""
    if not records:
        return {name: np.zeros(0) for name in COLUMNS}
    table = np.array([dataclasses.astuple(r) for r in records], dtype=np.float64)
    return {name: table[:, i] for i, name in enumerate(COLUMNS)}


def is_finite_record(record: StepRecord) -> bool:
    return all(math.isfinite(v) for v in dataclasses.astuple(record))
