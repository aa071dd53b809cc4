"""Build the ``marsnav_ros`` workspace with colcon and run the nodes as separate processes.

This is what ``ros2 launch marsnav_ros sim.launch.py`` does on a ROS 2 installation, written out
in Python because ``ros2 launch`` is not available as wheels: the same executables from the
colcon install space, the same parameters (:func:`marsnav.deploy.params.graph_parameters`), one
process per node talking over DDS.

Every child is started in a process group of its own and with ``PR_SET_PDEATHSIG`` (SIGTERM),
so that stopping the group ends everything it started, and a deployment killed outright (even
by SIGKILL) takes its nodes with it. Each deployment runs on a ROS domain of its own:
:func:`reserve_domain` takes the ``ROS_DOMAIN_ID`` the user set, unless another deployment holds
it (refused, naming that one), and otherwise a domain no other deployment on the machine holds
(an ``flock``'ed file per domain, recording its holder).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from marsnav import resources
from marsnav.deploy.params import (
    EPISODE_STARTED,
    NODE_EXECUTABLES,
    sim_progress_bound_s,
    to_ros_args,
)
from marsnav.deploy.shm import ShmFiles

ROS_NODES_DIR = resources.ros_package_source()
"""The package's source, shipped as package data (``ros_nodes/`` in the checkout)."""
PACKAGE = "marsnav_ros"
PACKAGE_DATA = ("sdf/mars_world*.sdf", "models/*.npz", "models/*.json")
"""Files beside the package's source (in the checkout, or the installed package's data) that it
installs besides its sources (a change rebuilds it)."""
DOMAIN_IDS = range(1, 101)
"""ROS domains a deployment picks from: the range safe for every DDS vendor."""
PARENT_DEATH_SIGNAL = signal.SIGTERM
"""What a child gets when the deployment dies: the nodes shut down as on Ctrl-C (zero Twist,
logs closed)."""


class DeployInterrupted(Exception):
    """SIGINT or SIGTERM reached ``marsnav deploy``: stop, keep what is done."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


# --- children that die with us -----------------------------------------------------------------

_PR_SET_PDEATHSIG = 1
_libc = ctypes.CDLL(None, use_errno=True)
_prctl = _libc.prctl
_prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]


def _die_with(parent_pid: int, niceness: int) -> None:
    """In the child between fork and exec: get PARENT_DEATH_SIGNAL when the parent dies (the
    setting survives exec), and exit now if it already died in between; lower its priority by
    ``niceness``. SIGINT back to its default: the deployment stops its children with SIGINT,
    and an ignored SIGINT survives exec (a job started with ``&`` by a script, a pytest-xdist
    worker, ignores it; a Python child then never installs its KeyboardInterrupt)."""
    _prctl(_PR_SET_PDEATHSIG, int(PARENT_DEATH_SIGNAL), 0, 0, 0)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    if os.getppid() != parent_pid:
        os._exit(1)
    if niceness:
        os.nice(niceness)


def spawn(args: Sequence[str], *, env: Mapping[str, str] | None = None, cwd: str | os.PathLike[str] | None = None,
          stdout: IO[Any] | int | None = None, niceness: int = 0) -> subprocess.Popen:
    """``Popen`` of a child in its own process group that dies with this process (``niceness``:
    lower its scheduling priority, for work that must not slow the nodes)."""
    parent = os.getpid()
    return subprocess.Popen(list(args), env=dict(env) if env is not None else None, cwd=cwd, stdout=stdout,
                            stderr=subprocess.STDOUT if stdout is not None else None, stdin=subprocess.DEVNULL,
                            start_new_session=True, preexec_fn=lambda: _die_with(parent, niceness))


def signal_group(process: subprocess.Popen, signum: int) -> None:
    """Send ``signum`` to the process group of ``process`` (the child and all it started)."""
    try:
        os.killpg(process.pid, signum)
    except ProcessLookupError:
        pass


def stop_child(process: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGINT to its group (and SIGCONT, so that a stopped child can act on it), then SIGKILL to
    the group if it does not exit in time; its exit status. (A group is signalled only while
    its leader is unreaped, so that the id cannot be another's.)"""
    if process.poll() is None:
        signal_group(process, signal.SIGINT)
        signal_group(process, signal.SIGCONT)
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        signal_group(process, signal.SIGKILL)
        return process.wait(timeout=10)


# --- the workspace -------------------------------------------------------------------------------

def _source_files(source: Path) -> list[Path]:
    files = [p for p in source.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    if source == ROS_NODES_DIR:
        files += [p for pattern in PACKAGE_DATA for p in source.parent.glob(pattern)]
    return sorted(files)


def _staged_source(source: Path, workspace: Path) -> Path:
    """What colcon builds: ``source`` itself in a checkout; outside one (an installed wheel, whose
    package data is no place to build in) a copy in ``workspace/src`` with the files of
    :data:`PACKAGE_DATA` beside it, where its ``setup.py`` looks for them."""
    checkout = resources.source_checkout()
    if checkout is not None and source.is_relative_to(checkout):
        return source
    staged = workspace / "src"
    shutil.rmtree(staged, ignore_errors=True)
    shutil.copytree(source, staged / source.name, ignore=shutil.ignore_patterns("__pycache__"))
    if source == ROS_NODES_DIR:
        for pattern in PACKAGE_DATA:
            for path in source.parent.glob(pattern):
                target = staged / path.relative_to(source.parent)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)
    return staged / source.name


def build_workspace(workspace: str | os.PathLike[str], source: Path = ROS_NODES_DIR,
                    force: bool = False) -> Path:
    """``colcon build`` the package into ``workspace`` (reused when up to date; one build at a
    time per workspace); returns the install space. Build output goes to
    ``workspace/colcon_build.log``. Outside a checkout (an installed wheel) colcon builds a copy of
    the shipped source in ``workspace/src`` (:func:`_staged_source`)."""
    workspace = Path(workspace).resolve()
    install = workspace / "install"
    stamp = install / PACKAGE / ".marsnav_source_stamp"
    if not (source / "package.xml").is_file():
        raise FileNotFoundError(f"ROS package source not found: {source / 'package.xml'}")
    workspace.mkdir(parents=True, exist_ok=True)
    with open(workspace / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another deployment building the same workspace: wait
        signature = "\n".join(f"{p.relative_to(source.parent) if p.is_relative_to(source.parent) else p} "
                              f"{p.stat().st_mtime_ns}" for p in _source_files(source))
        if not force and stamp.is_file() and stamp.read_text() == signature:
            return install
        colcon = Path(sys.executable).parent / "colcon"
        if not colcon.exists():
            found = shutil.which("colcon")
            if found is None:
                raise FileNotFoundError("colcon not found: install the ros extra (pip install -e '.[ros]')")
            colcon = Path(found)
        cmd = [str(colcon), "--log-base", str(workspace / "log"), "build", "--base-paths",
               str(_staged_source(source, workspace)),
               "--build-base", str(workspace / "build"), "--install-base", str(install)]
        log = workspace / "colcon_build.log"
        with open(log, "w") as handle:
            process = spawn(cmd, cwd=workspace, stdout=handle)
            try:
                code = process.wait(timeout=600)
            except BaseException:  # interrupted or timed out: the build and its children go
                stop_child(process, timeout_s=5.0)
                raise
        if code != 0:
            tail = log.read_text()[-3000:]
            raise RuntimeError(f"colcon build of {source} failed (exit {code}); see {log}:\n{tail}")
        stamp.write_text(signature)
        return install


# --- ROS domains ---------------------------------------------------------------------------------

def domain_id_for(pid: int | None = None) -> int:
    """Where the search for a free domain starts: from the process id, in 1..100."""
    return (os.getpid() if pid is None else pid) % 100 + 1


def domain_lock_dir() -> Path:
    """Where the per-domain lock files live (``$XDG_RUNTIME_DIR`` or the temp dir, per user)."""
    base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    return Path(base) / f"marsnav-ros-domains-{os.getuid()}"


class DomainHeld(RuntimeError):
    """The ROS domain asked for (``ROS_DOMAIN_ID``) is held by another marsnav deployment."""


@dataclass
class DomainLease:
    """A ROS domain held for one deployment until :meth:`release` (or the process ends)."""

    domain_id: int
    chosen: bool
    """True: picked here; False: the user's ``ROS_DOMAIN_ID`` (or the caller's) as given."""
    shared_with: str | None = None
    """The holder of a requested domain that this process itself reserved beforehand (a lease
    of its own, taken without an output directory, e.g. by a test for the deployments it runs)."""
    _handle: IO[str] | None = None

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()  # closing drops the flock
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _holder_record(out_dir: str | os.PathLike[str] | None) -> str:
    """What a lock file says about its holder: ``pid``, ``command`` and, for a deployment, its
    output directory (``out``), one ``key value`` per line."""
    try:
        command = Path("/proc/self/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        command = " ".join(sys.argv)
    lines = [f"pid {os.getpid()}", f"command {' '.join(command.split())}"]
    if out_dir is not None:
        lines.append(f"out {Path(out_dir).resolve()}")
    return "\n".join(lines) + "\n"


def parse_holder(text: str) -> dict[str, str]:
    """A lock file's holder record as ``{"pid": ..., "command": ..., "out": ...}`` (what it has)."""
    record = {}
    for line in text.splitlines():
        key, _, value = line.strip().partition(" ")
        if key in ("pid", "command", "out") and value:
            record[key] = value.strip()
    return record


def describe_holder(record: Mapping[str, str]) -> str:
    """``pid P (COMMAND), output in OUT`` from a holder record."""
    text = f"pid {record.get('pid', '?')}"
    if record.get("command"):
        text += f" ({record['command']})"
    if record.get("out"):
        text += f", output in {record['out']}"
    return text


def _try_lock(domain_id: int, out_dir: str | os.PathLike[str] | None = None) -> tuple[IO[str] | None, str | None]:
    directory = domain_lock_dir()
    directory.mkdir(parents=True, exist_ok=True)
    handle = open(directory / f"domain_{domain_id}.lock", "a+")  # noqa: SIM115 - kept open by the lease
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        if error.errno not in (errno.EAGAIN, errno.EACCES):
            raise
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        return None, holder
    handle.seek(0)
    handle.truncate()
    handle.write(_holder_record(out_dir))
    handle.flush()
    return handle, None


def reserve_domain(requested: int | None = None, environ: Mapping[str, str] | None = None, *,
                   out_dir: str | os.PathLike[str] | None = None) -> DomainLease:
    """The ROS domain of one deployment (``out_dir``: its output directory, recorded in the lock
    file with the process id and command line): ``requested``, else a ``ROS_DOMAIN_ID`` set in
    ``environ`` (default ``os.environ``); else the first of 1..100, searched from
    :func:`domain_id_for`, that no other deployment holds.

    A requested domain is locked like a chosen one, so two deployments on one domain never run
    at once: :class:`DomainHeld` (naming the holder's pid, command and output directory from the
    lock file) when another deployment holds it. The one exception is a lease this very process
    took beforehand without an output directory (a reservation for the deployments it runs, as
    the tests' leases are): that domain is used as reserved. ``ValueError`` for a
    ``ROS_DOMAIN_ID`` that is not a domain; ``RuntimeError`` when every domain is held."""
    environ = os.environ if environ is None else environ
    source = "the requested ROS domain"
    if requested is None and environ.get("ROS_DOMAIN_ID", "").strip():
        text = environ["ROS_DOMAIN_ID"].strip()
        if not text.isdigit() or not 0 <= int(text) <= 232:
            raise ValueError(f"ROS_DOMAIN_ID={text!r} is not a ROS domain (0..232); unset it to let "
                             "marsnav deploy pick one")
        requested, source = int(text), f"ROS_DOMAIN_ID={int(text)}"
    if requested is not None:
        handle, holder = _try_lock(requested, out_dir)
        if holder is None:
            return DomainLease(requested, False, None, handle)
        record = parse_holder(holder)
        if record.get("pid") != str(os.getpid()) or "out" in record:
            raise DomainHeld(f"{source} is held by another marsnav deployment, {describe_holder(record)} "
                             f"(lock {domain_lock_dir() / f'domain_{requested}.lock'}): two deployments on "
                             "one domain would drive each other's rover; unset ROS_DOMAIN_ID to let "
                             "marsnav deploy pick a free domain, or wait until that one ends")
        return DomainLease(requested, False, describe_holder(record), None)
    start = domain_id_for()
    for offset in range(len(DOMAIN_IDS)):
        candidate = DOMAIN_IDS[(start - DOMAIN_IDS.start + offset) % len(DOMAIN_IDS)]
        handle, _ = _try_lock(candidate, out_dir)
        if handle is not None:
            return DomainLease(candidate, True, None, handle)
    raise RuntimeError(f"every ROS domain in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is held by another "
                       f"deployment (locks in {domain_lock_dir()}); wait until one ends")


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    # Keep discovery on this machine (Jazzy and newer; ignored by Humble).
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("MUJOCO_GL", "osmesa")
    env.setdefault("PYOPENGL_PLATFORM", env["MUJOCO_GL"])
    env.setdefault("MPLBACKEND", "Agg")
    return env


# --- the nodes -----------------------------------------------------------------------------------

def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a live process (s), from ``/proc``; None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def process_state(pid: int) -> str | None:
    """The ``/proc`` state letter (``R``, ``S``, ``T`` stopped, ``Z`` zombie, ...), None when gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


class NodeProcess:
    """One node started from the install space the way a user runs it: source
    ``install/local_setup.sh``, then the console script (``exec``: signals reach the node)."""

    def __init__(self, install: Path, executable: str, params: Mapping[str, Any], env: Mapping[str, str],
                 log_dir: Path, extra_args: Iterable[str] = ()) -> None:
        self.name = executable
        script = install / PACKAGE / "lib" / PACKAGE / executable
        if not script.exists():
            raise FileNotFoundError(f"node executable not found in the install space: {script}")
        args = [str(script), *to_ros_args(params), *extra_args]
        command = f". {shlex.quote(str(install / 'local_setup.sh'))} && exec " + " ".join(map(shlex.quote, args))
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f"{executable}.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in wait()
        self.signalled = False
        self.cpu_s: float | None = None
        self.process = spawn(["bash", "-c", command], env=env, stdout=self._log)

    @property
    def pid(self) -> int:
        return self.process.pid

    def running(self) -> bool:
        return self.process.poll() is None

    def signal(self, signum: int = signal.SIGINT) -> None:
        if self.running():
            self.process.send_signal(signum)
            self.signalled = True

    def sample_cpu(self) -> None:
        """Keep the CPU time used so far (read before the process exits)."""
        cpu = cpu_seconds(self.pid)
        if cpu is not None:
            self.cpu_s = cpu

    def wait(self, timeout_s: float) -> int | None:
        """Exit status, or ``None`` if still running after ``timeout_s``."""
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None
        self._log.close()
        return code

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGINT (once: a second one could land while the interpreter is finalising) and SIGCONT
        (a stopped node acts on it), then SIGKILL to its process group if it does not exit in
        time."""
        if not self.signalled:
            self.signal(signal.SIGINT)
        if self.running():
            signal_group(self.process, signal.SIGCONT)
        code = self.wait(timeout_s)
        if code is None:
            signal_group(self.process, signal.SIGKILL)
            code = self.process.wait(timeout=10)
            self._log.close()
        return code

    def kill(self) -> None:
        if self.running():  # never a group whose leader is reaped: its id could be another's
            signal_group(self.process, signal.SIGKILL)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def error_line(self) -> str | None:
        """The node's one-line error (``<node>: error: ...``), if it printed one."""
        lines = [line for line in self.output().splitlines() if line.startswith(f"{self.name}: error")]
        return lines[-1] if lines else None

    def last_words(self, limit: int = 400) -> str | None:
        """What the node said last about its end: its one-line error, else its last non-empty
        line of output (stdout and stderr), at most ``limit`` characters; None when silent."""
        line = self.error_line()
        if line is None:
            lines = [text.strip() for text in self.output().splitlines() if text.strip()]
            line = lines[-1] if lines else None
        return line if line is None or len(line) <= limit else line[:limit - 3] + "..."


@dataclass(frozen=True)
class NodeFault:
    """A node that did not run to the end of the episode."""

    node: str
    kind: str
    """``exited`` (non-zero status), ``killed`` (by a signal), ``stopped`` (SIGSTOP'ed), ``hung``
    (the sim: no progress within :func:`marsnav.deploy.params.sim_progress_bound_s`) or
    ``timeout`` (the sim: the episode outlasted the deployment's wall-clock timeout)."""
    detail: str

    def message(self) -> str:
        return f"{self.node} {self.detail}"


class SimFault(RuntimeError):
    """The sim node stopped, hung or outlasted the timeout mid-episode (:meth:`Graph.wait_sim`):
    nobody else ends the episode, so the deployment stops it."""

    def __init__(self, fault: NodeFault) -> None:
        super().__init__(fault.message())
        self.fault = fault


def exit_fault(name: str, node: NodeProcess, code: int) -> NodeFault:
    """The fault of a node that exited with ``code`` (non-zero): killed by a signal, or exited
    with the last thing it said (:meth:`NodeProcess.last_words`)."""
    if code < 0:
        return NodeFault(name, "killed", f"was killed by {signal.Signals(-code).name}")
    words = node.last_words()
    return NodeFault(name, "exited", f"exited with status {code}" + (f" ({words})" if words else ""))


STOPPED = "stopped responding (process stopped, e.g. SIGSTOP)"
SHM_SAMPLE_S = 0.5
"""Wall seconds between two records of the nodes' Fast DDS files while they run."""

_live: set[NodeProcess] = set()
_live_lock = threading.Lock()


def kill_all() -> None:
    """SIGKILL every node process group this process started and has not stopped yet."""
    with _live_lock:
        for node in list(_live):
            node.kill()


class Graph:
    """The nodes as processes; a context manager that always stops them (the sim first, so that
    it writes the result of whatever ran)."""

    def __init__(self, install: Path, parameters: Mapping[str, Mapping[str, Any]], log_dir: Path,
                 domain_id: int, env: Mapping[str, str] | None = None) -> None:
        self.install = install
        self.parameters = parameters
        self.log_dir = log_dir
        self.env = ros_environment(domain_id, env)
        self.nodes: dict[str, NodeProcess] = {}
        self.shm = ShmFiles()
        """The Fast DDS shared-memory files of the nodes (recorded while they run, the abandoned
        ones removed once they have all exited)."""
        self.shm_removed: list[str] = []
        self.sim_fault: NodeFault | None = None
        """Set by :meth:`wait_sim` when the sim stopped, hung or outlasted the timeout."""
        self._shm_sampled = -math.inf

    def start(self, name: str) -> NodeProcess:
        node = NodeProcess(self.install, name, self.parameters[name], self.env, self.log_dir)
        self.nodes[name] = node
        with _live_lock:
            _live.add(node)
        return node

    def __enter__(self) -> Graph:
        try:
            for name in NODE_EXECUTABLES:
                if name in self.parameters:
                    self.start(name)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop every node (idempotent): the sim first, then the others in parallel; then
        remove the Fast DDS files a killed node left behind (:meth:`ShmFiles.remove_stale`)."""
        self.sample_shm(force=True)
        sim = self.nodes.get("sim")
        if sim is not None and sim.running():
            sim.signal(signal.SIGINT)  # the sim writes what ran so far
            signal_group(sim.process, signal.SIGCONT)  # (a stopped sim must run to write it)
            sim.wait(15.0)
        for node in self.nodes.values():
            if node.running():
                node.sample_cpu()
                node.signal(signal.SIGINT)  # signal all first: they shut down in parallel
        for node in self.nodes.values():
            node.stop()
            with _live_lock:
                _live.discard(node)
        self.shm_removed += self.shm.remove_stale()

    def sample_shm(self, force: bool = False) -> None:
        """Record the nodes' Fast DDS files (every :data:`SHM_SAMPLE_S` at most, unless ``force``)."""
        now = time.monotonic()
        if force or now - self._shm_sampled >= SHM_SAMPLE_S:
            self._shm_sampled = now
            self.shm.sample(node.pid for node in self.nodes.values() if node.running())

    def faults(self) -> list[NodeFault]:
        """Every node that has exited badly, been killed or is stopped (now), and the sim's
        fault found by :meth:`wait_sim` (hung, timed out)."""
        found = []
        for name, node in self.nodes.items():
            if name == "sim" and self.sim_fault is not None:
                found.append(self.sim_fault)
                continue
            code = node.process.poll()
            if code is None:
                if process_state(node.pid) == "T":
                    found.append(NodeFault(name, "stopped", STOPPED))
            elif code != 0:
                found.append(exit_fault(name, node, code))
        return found

    @property
    def episode_started(self) -> bool:
        """The sim has logged :data:`EPISODE_STARTED` (the graph was up, the first command came)."""
        sim = self.nodes.get("sim")
        return sim is not None and EPISODE_STARTED in sim.output()

    def wait_sim(self, timeout_s: float) -> int:
        """The sim's exit status once it has ended the episode (it does so itself when the
        controller is gone: ``stalled``), or once it died. ``RuntimeError`` naming a node that
        failed before the episode started (or refused to start, exit status 2: a parameter, the
        world); :class:`SimFault` (also kept as :attr:`sim_fault`) when the sim is stopped
        (``/proc`` state ``T``, SIGSTOP), makes no progress for
        :func:`~marsnav.deploy.params.sim_progress_bound_s` of wall time while the episode runs
        (no new row in ``motion_command``'s log, no end), or has not ended the episode after
        ``timeout_s`` of wall time: nobody else would end the episode then."""
        sim = self.nodes["sim"]
        bound_s = sim_progress_bound_s(self.parameters)
        log = Path(self.parameters["motion_command"]["log_path"]) if "motion_command" in self.parameters else None
        started = False
        progress: tuple[int, float] = (-1, time.monotonic())  # (log size, when it last changed)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for node in self.nodes.values():
                node.sample_cpu()
            self.sample_shm()
            code = sim.wait(0.2)
            if code is not None:
                return code
            if process_state(sim.pid) == "T":
                raise self._sim_failed(NodeFault("sim", "stopped", STOPPED))
            started = started or self.episode_started
            if started and log is not None:
                size = _size(log)
                now = time.monotonic()
                if size != progress[0]:
                    progress = (size, now)
                elif now - progress[1] > bound_s:
                    raise self._sim_failed(NodeFault("sim", "hung", f"made no progress for {bound_s:g} s of wall time "
                                               f"(no new row in {log.name}, and the episode did not end)"))
            for name, node in self.nodes.items():
                code = node.process.poll()
                if name == "sim" or code is None or code == 0:
                    continue
                if code == 2 or not (started or self.episode_started):  # it never joined the graph
                    raise RuntimeError(node.error_line() or f"{name} exited with status {code} before the "
                                       f"episode started; see {node.log_path}")
        raise self._sim_failed(NodeFault("sim", "timeout", f"did not end the episode within {timeout_s:g} s of "
                                         f"wall time (the deployment's timeout); logs in {self.log_dir}"))

    def _sim_failed(self, fault: NodeFault) -> SimFault:
        self.sim_fault = fault
        return SimFault(fault)


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return -1
