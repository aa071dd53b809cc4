"""Build the ``marsnav_ros`` workspace with colcon and run the nodes as separate processes.

This is what ``ros2 launch marsnav_ros sim.launch.py`` does on a ROS 2 installation, written out
in Python because ``ros2 launch`` is not available as wheels: the same executables from the
colcon install space, the same parameters (:func:`marsnav.deploy.params.graph_parameters`), one
process per node talking over DDS.

Every child is started in a process group of its own and with ``PR_SET_PDEATHSIG`` (SIGTERM),
so that stopping the group ends everything it started, and a deployment killed outright (even
by SIGKILL) takes its nodes with it. Each deployment runs on a ROS domain of its own:
:func:`reserve_domain` honours a ``ROS_DOMAIN_ID`` the user set, and otherwise takes a domain no
other deployment on the machine holds (an ``flock``'ed file per domain).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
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

from marsnav.deploy.params import EPISODE_STARTED, NODE_EXECUTABLES, to_ros_args

ROOT = Path(__file__).resolve().parents[2]
ROS_NODES_DIR = ROOT / "ros_nodes"
PACKAGE = "marsnav_ros"
PACKAGE_DATA = ("sdf/mars_world*.sdf", "models/*.npz", "models/*.json")
"""Repository files the package installs besides its sources (a change rebuilds it)."""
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
    ``niceness``."""
    _prctl(_PR_SET_PDEATHSIG, int(PARENT_DEATH_SIGNAL), 0, 0, 0)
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
        files += [p for pattern in PACKAGE_DATA for p in ROOT.glob(pattern)]
    return sorted(files)


def build_workspace(workspace: str | os.PathLike[str], source: Path = ROS_NODES_DIR,
                    force: bool = False) -> Path:
    """``colcon build`` the package into ``workspace`` (reused when up to date; one build at a
    time per workspace); returns the install space. Build output goes to
    ``workspace/colcon_build.log``."""
    workspace = Path(workspace).resolve()
    install = workspace / "install"
    stamp = install / PACKAGE / ".marsnav_source_stamp"
    if not (source / "package.xml").is_file():
        raise FileNotFoundError(f"ROS package source not found: {source / 'package.xml'}")
    workspace.mkdir(parents=True, exist_ok=True)
    with open(workspace / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another deployment building the same workspace: wait
        signature = "\n".join(f"{p.relative_to(ROOT) if p.is_relative_to(ROOT) else p} {p.stat().st_mtime_ns}"
                              for p in _source_files(source))
        if not force and stamp.is_file() and stamp.read_text() == signature:
            return install
        colcon = Path(sys.executable).parent / "colcon"
        if not colcon.exists():
            found = shutil.which("colcon")
            if found is None:
                raise FileNotFoundError("colcon not found: install the ros extra (pip install -e '.[ros]')")
            colcon = Path(found)
        cmd = [str(colcon), "--log-base", str(workspace / "log"), "build", "--base-paths", str(source),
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


@dataclass
class DomainLease:
    """A ROS domain held for one deployment until :meth:`release` (or the process ends)."""

    domain_id: int
    chosen: bool
    """True: picked here; False: the user's ``ROS_DOMAIN_ID`` (or the caller's) as given."""
    shared_with: str | None = None
    """The holder of a requested domain another deployment holds (it was honoured anyway)."""
    _handle: IO[str] | None = None

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()  # closing drops the flock
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _try_lock(domain_id: int) -> tuple[IO[str] | None, str | None]:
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
    handle.write(f"pid {os.getpid()}\n")
    handle.flush()
    return handle, None


def reserve_domain(requested: int | None = None, environ: Mapping[str, str] | None = None) -> DomainLease:
    """The ROS domain of one deployment: ``requested``, else a ``ROS_DOMAIN_ID`` set in
    ``environ`` (default ``os.environ``), honoured as given; else the first of 1..100, searched
    from :func:`domain_id_for`, that no other deployment holds. ``ValueError`` for a
    ``ROS_DOMAIN_ID`` that is not a domain; ``RuntimeError`` when every domain is held."""
    environ = os.environ if environ is None else environ
    if requested is None and environ.get("ROS_DOMAIN_ID", "").strip():
        text = environ["ROS_DOMAIN_ID"].strip()
        if not text.isdigit() or not 0 <= int(text) <= 232:
            raise ValueError(f"ROS_DOMAIN_ID={text!r} is not a ROS domain (0..232); unset it to let "
                             "marsnav deploy pick one")
        requested = int(text)
    if requested is not None:
        handle, holder = _try_lock(requested)
        return DomainLease(requested, False, holder, handle)
    start = domain_id_for()
    for offset in range(len(DOMAIN_IDS)):
        candidate = DOMAIN_IDS[(start - DOMAIN_IDS.start + offset) % len(DOMAIN_IDS)]
        handle, _ = _try_lock(candidate)
        if handle is not None:
            return DomainLease(candidate, True, None, handle)
    raise RuntimeError(f"every ROS domain in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is held by another "
                       f"deployment (locks in {domain_lock_dir()}); set ROS_DOMAIN_ID to share one")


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


@dataclass(frozen=True)
class NodeFault:
    """A node that did not run to the end of the episode."""

    node: str
    kind: str
    """``exited`` (non-zero status), ``killed`` (by a signal) or ``stopped`` (SIGSTOP'ed: hung)."""
    detail: str

    def message(self) -> str:
        return f"{self.node} {self.detail}"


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
        """Stop every node (idempotent): the sim first, then the others in parallel."""
        sim = self.nodes.get("sim")
        if sim is not None and sim.running():
            sim.signal(signal.SIGINT)  # the sim writes what ran so far
            sim.wait(15.0)
        for node in self.nodes.values():
            if node.running():
                node.sample_cpu()
                node.signal(signal.SIGINT)  # signal all first: they shut down in parallel
        for node in self.nodes.values():
            node.stop()
            with _live_lock:
                _live.discard(node)

    def faults(self) -> list[NodeFault]:
        """Every node but the sim that has exited badly, been killed or is stopped (now)."""
        found = []
        for name, node in self.nodes.items():
            if name == "sim":
                continue
            code = node.process.poll()
            if code is None:
                if process_state(node.pid) == "T":
                    found.append(NodeFault(name, "stopped", "stopped responding (process stopped, e.g. SIGSTOP)"))
            elif code < 0:
                found.append(NodeFault(name, "killed", f"was killed by {signal.Signals(-code).name}"))
            elif code != 0:
                error = node.error_line()
                found.append(NodeFault(name, "exited", f"exited with status {code}" + (f" ({error})" if error else "")))
        return found

    def wait_sim(self, timeout_s: float) -> int:
        """The sim's exit status once it has ended the episode (it does so itself when the
        controller is gone: ``stalled``); ``RuntimeError`` naming a node that failed before the
        episode started (or refused to start, exit status 2: a parameter, the world),
        ``TimeoutError`` after ``timeout_s`` of wall time."""
        sim = self.nodes["sim"]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for node in self.nodes.values():
                node.sample_cpu()
            code = sim.wait(0.2)
            if code is not None:
                return code
            started = None
            for name, node in self.nodes.items():
                code = node.process.poll()
                if name == "sim" or code is None or code == 0:
                    continue
                if started is None:
                    started = EPISODE_STARTED in sim.output()
                if code == 2 or not started:  # it never joined the graph: no episode to wait for
                    raise RuntimeError(node.error_line() or f"{name} exited with status {code} before the "
                                       f"episode started; see {node.log_path}")
        raise TimeoutError(f"the episode did not finish within {timeout_s:g} s of wall time; logs in {self.log_dir}")
