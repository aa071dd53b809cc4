"""The Fast DDS shared-memory files of a deployment's processes, and their removal after a kill.

Fast DDS's shared-memory transport keeps its objects as files in ``/dev/shm``: a segment per
participant (``fastdds_<16 hex>``, Jazzy's Fast DDS 2: ``fastrtps_...``), a port per listening
locator (``fastdds_port<N>``), the port's mutex (``sem.fastdds_port<N>_mutex``) and, for each
segment or port it owns, a lock file (``<name>_el``, or ``_sl`` for a shared port) on which the
owner holds an ``flock`` while it is alive. A participant that shuts down removes what it owns;
one that is killed (SIGKILL) leaves its files behind for good, and the ports it was writing to
stay too (their owners found them still referenced).

:class:`ShmFiles` records, while the deployment's processes run, every such file they have mapped
(``/proc/PID/maps``) or open (``/proc/PID/fd``: the lock files), with its inode. After they have
all exited, :meth:`ShmFiles.remove_stale` removes exactly those of them that are left and
abandoned: a group (``name``, ``name_el``, ``name_sl``, ``sem.name_mutex``) goes only when every
lock file of it is one we recorded (same inode: not recreated by a newer participant) and nobody
holds it now (we take the lock ourselves while removing), and each file only when it is still the
one we recorded. So a live participant's files, another deployment's included (a shared
``ROS_DOMAIN_ID``), are never touched. (Fast DDS's own ``fastdds shm clean`` removes every
unlocked file of the machine, whoever's, without the inode check.)
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
from collections.abc import Iterable
from pathlib import Path

SHM_DIR = Path("/dev/shm")
PREFIXES = ("fastdds_", "fastrtps_")
"""Fast DDS 3 (Kilted) names its files ``fastdds_*``, Fast DDS 2 (Jazzy, Humble) ``fastrtps_*``."""
LOCK_SUFFIXES = ("_el", "_sl")
_NAME = re.compile(r"^(?:sem\.)?(?:fastdds|fastrtps)_[A-Za-z0-9_.]+$")


def group_of(name: str) -> str:
    """The segment or port a Fast DDS file belongs to: ``fastdds_port7411`` for
    ``fastdds_port7411``, ``fastdds_port7411_el`` and ``sem.fastdds_port7411_mutex``."""
    if name.startswith("sem.") and name.endswith("_mutex"):
        return name[len("sem."):-len("_mutex")]
    for suffix in LOCK_SUFFIXES:
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return name


def group_files(group: str) -> tuple[str, ...]:
    """Every file name a segment or port may have."""
    return (group, *(group + s for s in LOCK_SUFFIXES), f"sem.{group}_mutex")


def is_fast_dds_file(name: str) -> bool:
    return bool(_NAME.match(name)) and group_of(name).startswith(PREFIXES)


def _inode(path: Path) -> int | None:
    try:
        return path.stat().st_ino
    except OSError:
        return None


class ShmFiles:
    """The Fast DDS files of a set of processes, recorded by :meth:`sample` while they run."""

    def __init__(self, shm_dir: str | os.PathLike[str] = SHM_DIR) -> None:
        self.shm_dir = Path(shm_dir)
        self.seen: dict[str, int] = {}
        """File name -> inode, as mapped or held open by one of the processes."""

    def sample(self, pids: Iterable[int]) -> None:
        """Record the Fast DDS files the live processes ``pids`` have mapped or open (a process
        that is gone, or not ours to read, is skipped)."""
        prefix = str(self.shm_dir).rstrip("/") + "/"
        for pid in pids:
            try:
                maps = Path(f"/proc/{pid}/maps").read_text(errors="replace")
            except OSError:
                continue
            for line in maps.splitlines():
                fields = line.split(None, 5)
                if len(fields) == 6 and fields[5].startswith(prefix):
                    name = fields[5][len(prefix):]
                    if "/" not in name and is_fast_dds_file(name) and fields[4].isdigit():
                        self.seen[name] = int(fields[4])
            fd_dir = Path(f"/proc/{pid}/fd")
            try:
                fds = list(fd_dir.iterdir())
            except OSError:
                continue
            for fd in fds:
                try:
                    target = os.readlink(fd)
                    if not target.startswith(prefix):
                        continue
                    inode = os.stat(fd).st_ino
                except OSError:
                    continue
                name = target[len(prefix):]
                if "/" not in name and is_fast_dds_file(name):
                    self.seen[name] = inode

    def left(self) -> list[str]:
        """The recorded files that still exist as recorded (same inode)."""
        return sorted(n for n, ino in self.seen.items() if _inode(self.shm_dir / n) == ino)

    def remove_stale(self) -> list[str]:
        """Remove the recorded files nobody uses any more (see the module docstring); the names
        removed. Call it once the recorded processes have exited."""
        removed: list[str] = []
        for group in sorted({group_of(name) for name in self.seen}):
            removed += self._remove_group(group)
        return removed

    def _remove_group(self, group: str) -> list[str]:
        held: list[int] = []
        try:
            for lock in (group + s for s in LOCK_SUFFIXES):
                path = self.shm_dir / lock
                try:
                    fd = os.open(path, os.O_RDWR | os.O_NOFOLLOW)
                except FileNotFoundError:
                    continue
                except OSError:
                    return []
                held.append(fd)
                if os.fstat(fd).st_ino != self.seen.get(lock):
                    return []  # a lock file we never saw: a newer participant's
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as error:
                    if error.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                        return []  # its owner is alive
                    raise
            removed = []
            for name in group_files(group):
                path = self.shm_dir / name
                recorded = name in self.seen and _inode(path) == self.seen[name]
                # The port's mutex is not kept mapped (so never recorded): it goes with its port.
                mutex = name == f"sem.{group}_mutex" and group in removed
                if recorded or mutex:
                    try:
                        path.unlink()
                    except FileNotFoundError:
                        continue
                    removed.append(name)
            return removed
        finally:
            for fd in held:
                os.close(fd)
