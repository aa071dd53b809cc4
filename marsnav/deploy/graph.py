"""Build the ``marsnav_ros`` workspace with colcon and run the nodes as separate processes.

This is what ``ros2 launch marsnav_ros sim.launch.py`` does on a ROS 2 installation, written out
in Python because ``ros2 launch`` is not available as wheels: the same executables from the
colcon install space, the same parameters (:func:`marsnav.deploy.params.graph_parameters`), one
process per node talking over DDS.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from marsnav.deploy.params import to_ros_args

ROS_NODES_DIR = Path(__file__).resolve().parents[2] / "ros_nodes"
PACKAGE = "marsnav_ros"


def _source_files(source: Path) -> list[Path]:
    return sorted(p for p in source.rglob("*") if p.is_file() and "__pycache__" not in p.parts)


def build_workspace(workspace: str | os.PathLike[str], source: Path = ROS_NODES_DIR,
                    force: bool = False) -> Path:
    """``colcon build`` the package into ``workspace`` (reused when up to date); returns the
    install space. Build output goes to ``workspace/colcon_build.log``."""
    workspace = Path(workspace).resolve()
    install = workspace / "install"
    stamp = install / PACKAGE / ".marsnav_source_stamp"
    if not (source / "package.xml").is_file():
        raise FileNotFoundError(f"ROS package source not found: {source / 'package.xml'}")
    signature = "\n".join(f"{p.relative_to(source)} {p.stat().st_mtime_ns}" for p in _source_files(source))
    if not force and stamp.is_file() and stamp.read_text() == signature:
        return install
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        found = shutil.which("colcon")
        if found is None:
            raise FileNotFoundError("colcon not found: install the ros extra (pip install -e '.[ros]')")
        colcon = Path(found)
    workspace.mkdir(parents=True, exist_ok=True)
    cmd = [str(colcon), "--log-base", str(workspace / "log"), "build", "--base-paths", str(source),
           "--build-base", str(workspace / "build"), "--install-base", str(install)]
    log = workspace / "colcon_build.log"
    with open(log, "w") as handle:
        done = subprocess.run(cmd, cwd=workspace, stdout=handle, stderr=subprocess.STDOUT, timeout=600)
    if done.returncode != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"colcon build of {source} failed (exit {done.returncode}); see {log}:\n{tail}")
    stamp.write_text(signature)
    return install


def domain_id_for(pid: int | None = None) -> int:
    """A ROS_DOMAIN_ID from the process id, in the range safe for every DDS vendor (1..100)."""
    return (os.getpid() if pid is None else pid) % 100 + 1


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
        self.process = subprocess.Popen(["bash", "-c", command], env=dict(env), stdout=self._log,
                                        stderr=subprocess.STDOUT, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def running(self) -> bool:
        return self.process.poll() is None

    def signal(self, signum: int = signal.SIGINT) -> None:
        if self.running():
            self.process.send_signal(signum)
            self.signalled = True

    def wait(self, timeout_s: float) -> int | None:
        """Exit status, or ``None`` if still running after ``timeout_s``."""
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None
        self._log.close()
        return code

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGINT (once: a second one could land while the interpreter is finalising), then
        SIGKILL if it does not exit in time (only this process, by its pid)."""
        if not self.signalled:
            self.signal(signal.SIGINT)
        code = self.wait(timeout_s)
        if code is None:
            self.process.kill()
            code = self.process.wait(timeout=10)
            self._log.close()
        return code

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")


class Graph:
    """The three nodes as processes; a context manager that always stops them."""

    def __init__(self, install: Path, parameters: Mapping[str, Mapping[str, Any]], log_dir: Path,
                 domain_id: int | None = None, start_sim: bool = True) -> None:
        self.install = install
        self.parameters = parameters
        self.log_dir = log_dir
        self.env = ros_environment(domain_id if domain_id is not None else domain_id_for())
        self.nodes: dict[str, NodeProcess] = {}
        self.start_sim = start_sim

    def start(self, name: str) -> NodeProcess:
        node = NodeProcess(self.install, name, self.parameters[name], self.env, self.log_dir)
        self.nodes[name] = node
        return node

    def __enter__(self) -> Graph:
        for name in ("obstacle_detector", "motion_command") + (("sim",) if self.start_sim else ()):
            self.start(name)
        return self

    def __exit__(self, *exc: object) -> None:
        for node in self.nodes.values():  # signal all first: they shut down in parallel
            node.signal(signal.SIGINT)
        for node in self.nodes.values():
            node.stop()

    def wait_sim(self, timeout_s: float) -> int:
        sim = self.nodes["sim"]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            code = sim.wait(0.2)
            if code is not None:
                return code
            for name, node in self.nodes.items():
                if name != "sim" and not node.running() and node.process.returncode not in (0, None):
                    raise RuntimeError(f"{name} exited with status {node.process.returncode}:\n"
                                       f"{node.output()[-3000:]}")
        raise TimeoutError(f"the episode did not finish within {timeout_s} s; logs in {self.log_dir}")
