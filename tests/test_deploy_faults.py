"""``marsnav deploy``'s fault paths that need no ROS graph: nothing lost, nothing left behind.

* the Fast DDS shared-memory files of killed processes (real processes holding real locks and
  mappings in a directory standing in for ``/dev/shm``): removed, and never a live one's;
* a log row cut short by a killed writer; the deployment's result as a frozen dataclass that
  reads ``summary.json`` back (the shipped ``docs/deploy/summary.json`` included);
* a sim that hangs without being stopped: found by the log not growing within the bound the
  configuration gives;
* flags refused before anything starts: an absurd command latency, an ``--out`` that cannot be
  used (exit 2, one line naming the flag).

The process-level fault runs (SIGKILL and SIGSTOP of each node, signals to ``deploy``) are in
``tests/test_faults_ros.py``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from marsnav.cli import main
from marsnav.deploy import params as deploy_params
from marsnav.deploy.graph import Graph, SimFault, spawn
from marsnav.deploy.orchestrator import ABORTED, DeploymentResult
from marsnav.deploy.params import (
    EPISODE_STARTED,
    SIM_DEFAULTS,
    graph_parameters,
    max_command_latency_ms,
    sim_progress_bound_s,
    validate_sim,
)
from marsnav.deploy.shm import ShmFiles, group_of
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.system import SystemConfig
from marsnav.telemetry.log import RoverLogWriter, StepRecord, drop_partial_row, read_log

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = SystemConfig()


# --- Fast DDS files of killed processes ------------------------------------------------------------

OWNER = textwrap.dedent("""
    # A stand-in participant: owns segments and ports (file + flock'ed lock file, mapped) in
    # SHM, maps other files it writes to, then says "ready" and waits to be killed.
    import fcntl, mmap, os, sys, time
    shm = sys.argv[1]
    owned, mapped = ([n for n in arg.split(",") if n] for arg in sys.argv[2:4])
    keep = []
    def mapping(name):
        fd = os.open(os.path.join(shm, name), os.O_RDWR | os.O_CREAT, 0o644)
        os.ftruncate(fd, 4096)
        keep.append(mmap.mmap(fd, 4096))
        os.close(fd)  # Fast DDS keeps the mapping, not the descriptor
    for name in owned:
        lock = os.open(os.path.join(shm, name + "_el"), os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        keep.append(lock)
        mapping(name)
        if "port" in name:
            open(os.path.join(shm, "sem." + name + "_mutex"), "w").close()
    for name in mapped:
        mapping(name)
    print("ready", flush=True)
    time.sleep(600)
""")


def owner(shm: Path, owned: list[str], mapped: list[str] = ()) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-c", OWNER, str(shm), ",".join(owned), ",".join(mapped)],
                               stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "ready"
    return process


def killed(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)


def files(shm: Path) -> set[str]:
    return {p.name for p in shm.iterdir()}


def test_the_files_of_a_killed_participant_are_removed_and_a_live_ones_kept(tmp_path) -> None:
    shm = tmp_path / "shm"
    shm.mkdir()
    live = owner(shm, ["fastdds_fedcba9876543210", "fastdds_port7413"])
    try:
        live_files = files(shm)
        # The deployment's node: its own segment and port, and it writes to the live one's port.
        node = owner(shm, ["fastdds_0123456789abcdef", "fastdds_port7411"], ["fastdds_port7413"])
        mine = files(shm) - live_files
        assert mine == {"fastdds_0123456789abcdef", "fastdds_0123456789abcdef_el", "fastdds_port7411",
                        "fastdds_port7411_el", "sem.fastdds_port7411_mutex"}
        recorded = ShmFiles(shm)
        recorded.sample([node.pid])
        assert "fastdds_port7413" in recorded.seen and "fastdds_port7411_el" in recorded.seen
        killed(node)
        assert files(shm) == live_files | mine  # what a SIGKILL leaves: everything
        removed = recorded.remove_stale()
        assert set(removed) == mine
        assert files(shm) == live_files  # the live participant's files, mapped by the dead one too, stay
        assert recorded.remove_stale() == []
    finally:
        killed(live)


def test_a_port_whose_owner_exited_but_a_killed_writer_kept_is_removed(tmp_path) -> None:
    """A port stays when a process that wrote to it was killed, though its owner shut down
    cleanly (and removed its lock file): nobody listens on it any more."""
    shm = tmp_path / "shm"
    shm.mkdir()
    other = owner(shm, ["fastdds_port7415"])
    node = owner(shm, [], ["fastdds_port7415"])
    recorded = ShmFiles(shm)
    recorded.sample([node.pid, other.pid])
    killed(other)
    (shm / "fastdds_port7415_el").unlink()  # the owner's clean shutdown: its lock goes
    killed(node)
    assert set(recorded.remove_stale()) == {"fastdds_port7415", "sem.fastdds_port7415_mutex"}
    assert files(shm) == set()


def test_the_files_a_newer_participant_took_over_are_never_removed_while_it_lives(tmp_path) -> None:
    """A killed node's port taken over by a participant started since (another deployment's):
    the names we recorded are its files now, recreated or reopened, and locked."""
    shm = tmp_path / "shm"
    shm.mkdir()
    node = owner(shm, ["fastdds_port7417"])
    recorded = ShmFiles(shm)
    recorded.sample([node.pid])
    killed(node)
    for name in ("fastdds_port7417", "fastdds_port7417_el"):
        (shm / name).unlink()
    recreated = owner(shm, ["fastdds_port7417"])  # the same names, new files, locked
    try:
        assert recorded.remove_stale() == []
    finally:
        killed(recreated)
    reopened = owner(shm, ["fastdds_port7417"])  # the same files (a zombie port taken over)
    try:
        recorded.seen = {name: (shm / name).stat().st_ino for name in files(shm)}
        assert recorded.remove_stale() == []
        assert files(shm) == {"fastdds_port7417", "fastdds_port7417_el", "sem.fastdds_port7417_mutex"}
    finally:
        killed(reopened)


def test_only_fast_dds_files_are_recorded(tmp_path) -> None:
    shm = tmp_path / "shm"
    shm.mkdir()
    node = owner(shm, ["fastrtps_0123456789abcdef"], ["lttng-ust-wait-6", "fastrtps_port7411"])
    recorded = ShmFiles(shm)
    recorded.sample([node.pid])
    killed(node)
    assert set(recorded.seen) == {"fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el", "fastrtps_port7411"}
    assert group_of("sem.fastrtps_port7411_mutex") == group_of("fastrtps_port7411_el") == "fastrtps_port7411"
    recorded.remove_stale()
    assert files(shm) == {"lttng-ust-wait-6"}


# --- the log and the summary -------------------------------------------------------------------------

def a_row(t: float) -> StepRecord:
    return StepRecord(t, 1.0, 2.0, 0.5, 1.0, 0.0, 0.5, 0.0, 1.0, 0.0, 3.0, 10.0, 0.5, 0.0, 0.0)


def test_a_row_cut_short_by_a_killed_writer_is_dropped_and_the_rest_reads_back(tmp_path) -> None:
    path = tmp_path / "rover_log.txt"
    with RoverLogWriter(path) as log:
        for t in range(3):
            log.write(a_row(float(t)))
    whole = path.read_text()
    assert drop_partial_row(path) is False and path.read_text() == whole
    with open(path, "a") as handle:
        handle.write("3.0 1.0 2.0 0.5 1.0")  # killed mid-line
    with pytest.raises(ValueError, match="expected 16 columns"):
        read_log(path)
    assert drop_partial_row(path) is True
    assert read_log(path) == [a_row(float(t)) for t in range(3)] and path.read_text() == whole
    assert drop_partial_row(tmp_path / "none.txt") is False


def test_the_result_is_frozen_and_reads_the_shipped_summary_back_key_for_key() -> None:
    document = json.loads((ROOT / "docs" / "deploy" / "summary.json").read_text())
    result = DeploymentResult.from_dict(document)
    assert result.to_dict() == document and list(result.to_dict()) == list(document)
    assert DeploymentResult.read(ROOT / "docs" / "deploy" / "summary.json") == result
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.event = "hit"  # type: ignore[misc]
    copied = result.to_dict()
    copied["contacts"].append({"boulder": 0})
    assert result.contacts == []  # to_dict hands out a copy
    del document["faults"]
    document["extra"] = 1
    with pytest.raises(ValueError, match="missing faults; unknown extra"):
        DeploymentResult.from_dict(document)


def test_an_aborted_result_round_trips_with_what_the_sim_took_with_it_unknown(tmp_path) -> None:
    document = json.loads((ROOT / "docs" / "deploy" / "summary.json").read_text())
    document.update(event=ABORTED, contacts=None, min_clearance_m=None, stops=None, missing_commands=None,
                    faults=["sim was killed by SIGKILL"])
    result = DeploymentResult.from_dict(document)
    path = result.write(tmp_path / "summary.json")
    assert DeploymentResult.read(path) == result and json.loads(path.read_text())["contacts"] is None


# --- a sim that hangs without being stopped ---------------------------------------------------------

def test_the_progress_bound_follows_the_configuration() -> None:
    lockstep = graph_parameters(str(SHIPPED_WORLD), "straight_line", "log.txt", DEFAULT)
    periods = SIM_DEFAULTS["max_missing_commands"] + 2 + 2  # + stale_cycles + the last wait and the result
    assert sim_progress_bound_s(lockstep) == periods * SIM_DEFAULTS["lockstep_timeout_s"] + deploy_params.PROGRESS_GRACE_S
    slow = graph_parameters(str(SHIPPED_WORLD), "straight_line", "log.txt", DEFAULT, lockstep=False,
                            real_time_factor=0.1)
    assert sim_progress_bound_s(slow) == periods * DEFAULT.env.dt_s / 0.1 + deploy_params.PROGRESS_GRACE_S


def fake_install(tmp_path: Path, sim_script: str) -> Path:
    """An install space whose ``sim`` is ``sim_script`` (the other nodes are not started)."""
    install = tmp_path / "install"
    lib = install / "marsnav_ros" / "lib" / "marsnav_ros"
    lib.mkdir(parents=True)
    (install / "local_setup.sh").write_text("")
    script = lib / "sim"
    script.write_text(f"#!{sys.executable}\n{sim_script}")
    script.chmod(0o755)
    return install


_IGNORES_SIGINT = ("import sys; mask = next(int(l.split()[1], 16) for l in open('/proc/self/status') "
                   "if l.startswith('SigIgn:')); sys.exit(mask >> 1 & 1)")
"""A child that exits 1 when it ignores SIGINT (bit 1 of ``SigIgn``: signal 2), 0 when not."""


def test_a_child_acts_on_sigint_though_its_parent_ignores_it() -> None:
    """The deployment stops its children with SIGINT; a parent that ignores SIGINT (a pytest-xdist
    worker, a job a script starts with ``&``) would pass that on through exec, and a node, the
    renderer, would sit out every stop until the SIGKILL."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        plain = subprocess.run([sys.executable, "-c", _IGNORES_SIGINT], timeout=30)
        spawned = spawn([sys.executable, "-c", _IGNORES_SIGINT])
        assert spawned.wait(timeout=30) == 0
    finally:
        signal.signal(signal.SIGINT, previous)
    assert plain.returncode == 1  # what an ordinary child of this parent inherits


def test_a_sim_that_hangs_without_being_stopped_is_found_by_the_log_not_growing(tmp_path, monkeypatch) -> None:
    """A process that logs the episode's start and then never progresses (state S, not T:
    a deadlock), while motion_command's log stays as it is: a SimFault within the bound."""
    monkeypatch.setattr(deploy_params, "PROGRESS_GRACE_S", 0.5)
    install = fake_install(tmp_path, f"import time\nprint({EPISODE_STARTED!r}, flush=True)\ntime.sleep(600)\n")
    log = tmp_path / "rover_log.txt"
    log.write_text("# header\n")
    params = graph_parameters(str(SHIPPED_WORLD), "straight_line", str(log), DEFAULT,
                              lockstep_timeout_s=0.1, max_missing_commands=1)
    params = {"motion_command": params["motion_command"], "sim": params["sim"]}
    bound = sim_progress_bound_s(params)
    assert bound == pytest.approx((1 + 2 + 2) * 0.1 + 0.5)  # max_missing_commands + stale_cycles + 2 periods
    graph = Graph(install, params, tmp_path / "logs", domain_id=1)
    graph.start("sim")  # motion_command's log, but only the sim runs
    try:
        started = time.monotonic()
        with pytest.raises(SimFault, match=r"sim made no progress for 1 s of wall time \(no new row in "
                                           r"rover_log\.txt, and the episode did not end\)"):
            graph.wait_sim(60.0)
        assert time.monotonic() - started < 20.0
        assert graph.sim_fault is not None and graph.sim_fault.kind == "hung"
        assert [f.message() for f in graph.faults()] == [graph.sim_fault.message()]
    finally:
        graph.stop()
    assert graph.nodes["sim"].process.returncode is not None


def test_a_sim_whose_log_grows_is_not_hung(tmp_path, monkeypatch) -> None:
    """The same bound, the log growing (a row a period): the episode runs to its end."""
    monkeypatch.setattr(deploy_params, "PROGRESS_GRACE_S", 0.5)
    log = tmp_path / "rover_log.txt"
    install = fake_install(tmp_path, textwrap.dedent(f"""
        import time
        print({EPISODE_STARTED!r}, flush=True)
        for i in range(12):
            time.sleep(0.25)
            with open({str(log)!r}, "a") as handle:
                handle.write("row\\n")
    """))
    params = graph_parameters(str(SHIPPED_WORLD), "straight_line", str(log), DEFAULT,
                              lockstep_timeout_s=0.1, max_missing_commands=1)
    params = {"motion_command": params["motion_command"], "sim": params["sim"]}
    graph = Graph(install, params, tmp_path / "logs", domain_id=1)
    graph.start("sim")
    try:
        assert graph.wait_sim(60.0) == 0  # 3 s of episode, far beyond the 1 s bound
    finally:
        graph.stop()
    assert graph.faults() == []


def test_a_stopped_sim_is_found_at_once_and_resumed_to_stop(tmp_path) -> None:
    install = fake_install(tmp_path, textwrap.dedent(f"""
        import signal, sys, time
        signal.signal(signal.SIGINT, lambda *_: (print("stopping", flush=True), sys.exit(0)))
        print({EPISODE_STARTED!r}, flush=True)
        time.sleep(600)
    """))
    params = graph_parameters(str(SHIPPED_WORLD), "straight_line", str(tmp_path / "log.txt"), DEFAULT)
    graph = Graph(install, {"motion_command": params["motion_command"], "sim": params["sim"]}, tmp_path / "logs",
                  domain_id=1)
    sim = graph.start("sim")
    try:
        deadline = time.monotonic() + 30
        while EPISODE_STARTED not in sim.output() and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(sim.pid, signal.SIGSTOP)
        started = time.monotonic()
        with pytest.raises(SimFault, match=r"sim stopped responding \(process stopped, e\.g\. SIGSTOP\)"):
            graph.wait_sim(60.0)
        assert time.monotonic() - started < 5.0
    finally:
        graph.stop()
    assert sim.process.returncode == 0 and "stopping" in sim.output()  # it ran again to take the SIGINT


def test_a_node_that_exits_badly_is_named_with_its_last_line(tmp_path) -> None:
    """The generic fault of a node's error exit: its one-line error if it printed one, else the
    last line it printed (what summary.json's faults then say)."""
    install = fake_install(tmp_path, "")
    lib = install / "marsnav_ros" / "lib" / "marsnav_ros"
    scripts = {"motion_command": "print('motion_command: error: policy failed 3 cycles in a row')\n"
                                 "print('[INFO] shutting down')\nraise SystemExit(1)\n",
               "command_watchdog": "print('first')\nprint('foreign publisher on /rover_blue_cmd_vel: intruder')\n"
                                   "raise SystemExit(4)\n",
               "obstacle_detector": "import os, signal\nos.kill(os.getpid(), signal.SIGKILL)\n"}
    for name, text in scripts.items():
        (lib / name).write_text(f"#!{sys.executable}\n{text}")
        (lib / name).chmod(0o755)
    params = graph_parameters(str(SHIPPED_WORLD), "straight_line", str(tmp_path / "log.txt"), DEFAULT)
    graph = Graph(install, params, tmp_path / "logs", domain_id=1)
    for name in scripts:
        graph.start(name).wait(30)
    assert sorted(f.message() for f in graph.faults()) == [
        "command_watchdog exited with status 4 (foreign publisher on /rover_blue_cmd_vel: intruder)",
        "motion_command exited with status 1 (motion_command: error: policy failed 3 cycles in a row)",
        "obstacle_detector was killed by SIGKILL",
    ]
    graph.stop()


# --- flags refused before anything starts ------------------------------------------------------------

def run(capsys, *argv: str) -> tuple[int, list[str]]:
    code = main(list(argv))
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("latency", "words"), [
    ("1e9", "--command-latency-ms must be below one control period (1000 ms: env.dt_s = 1 s), got 1e+09"),
    ("1000", "--command-latency-ms must be below one control period (1000 ms: env.dt_s = 1 s), got 1000"),
    ("inf", "--command-latency-ms must be a finite number of milliseconds, got inf"),
    ("nan", "--command-latency-ms must be a finite number of milliseconds, got nan"),
])
def test_an_absurd_command_latency_is_refused_naming_the_flag(tmp_path, capsys, latency, words) -> None:
    code, err = run(capsys, "deploy", "--policy", "straight_line", "--free-running", "--rtf", "5",
                    "--command-latency-ms", latency, "--out", str(tmp_path / "o"))
    assert (code, err) == (2, [f"marsnav deploy: {words}"])
    assert not (tmp_path / "o").exists()


def test_the_sim_node_refuses_a_command_latency_of_a_period_or_more() -> None:
    params = {**graph_parameters(str(SHIPPED_WORLD), "straight_line", "log.txt", DEFAULT)["sim"]}
    params = {**SIM_DEFAULTS, **params}
    validate_sim({**params, "command_latency_ms": max_command_latency_ms(DEFAULT) - 1.0})
    with pytest.raises(ValueError, match=r"parameter command_latency_ms must be below one control period "
                                         r"\(1000 ms: env.dt_s = 1 s\), got 1000000000.0"):
        validate_sim({**params, "command_latency_ms": 1e9})


@pytest.mark.timeout(60)
def test_an_out_that_cannot_be_used_is_refused_naming_out(tmp_path, capsys) -> None:
    long = tmp_path / ("x" * 300) / "run"
    code, err = run(capsys, "deploy", "--policy", "straight_line", "--out", str(long))
    assert code == 2 and len(err) == 1, err
    # (the shared rule of marsnav.cli.output_dir says what is wrong; a long path may be clipped)
    assert err[0].startswith("marsnav deploy: error: --out /") and " cannot be " in err[0], err
    assert "Errno" not in err[0] and "Traceback" not in err[0]
    assert list(tmp_path.iterdir()) == []
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    code, err = run(capsys, "deploy", "--policy", "straight_line", "--out", str(a_file))
    assert (code, err) == (2, [f"marsnav deploy: error: --out {a_file} is a file, not a folder; give a folder "
                               "(it is created if missing)"])
    assert a_file.read_text() == "keep me"
