"""Lockstep is deterministic: the same deployment twice, once with both cores busy, writes the
same ``rover_log.txt``, byte for byte (issue 21, item 7).

``marsnav deploy`` runs as a process, as a user runs it, with the shipped world and policy; the
second run shares the machine with two busy loops (``python -c 'while True: pass'``, one per
core of the 2-core machine the tests run on, killed afterwards). The log has no wall-clock field
(``time_s`` is sim time, every other column a pose, the obstacle data or the decision), so the
two files are compared whole. Before the fix the first pose was re-sent until a command came,
the obstacle detector answered every copy, and an answer arriving after motion_command's first
decision was taken as the next pose's obstacle data: whether every row of the episode carried
its own pose's distance or the previous pose's depended on the scheduling (F3 gave 46 cycles on a
loaded machine, 45 on an idle one).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from marsnav.deploy.obstacles import ObstacleDetector  # noqa: E402
from marsnav.deploy.orchestrator import DEFAULT_WORLD  # noqa: E402
from marsnav.deploy.scenario import checked_scenario  # noqa: E402
from marsnav.system import SystemConfig  # noqa: E402
from marsnav.telemetry import read_log  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BUSY_LOOPS = 2
"""Busy processes beside the loaded run: one per core of the machine the tests run on."""


@pytest.fixture(scope="module")
def workspace(ros_workspace) -> Path:
    return ros_workspace


@contextmanager
def busy_cores(n: int) -> Iterator[list[subprocess.Popen]]:
    """``n`` processes spinning a core each, killed (by their own pid) when the block ends."""
    loops = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield loops
    finally:
        for loop in loops:
            loop.kill()
        for loop in loops:
            loop.wait(timeout=30)


def deploy(out: Path, workspace: Path, backend: str) -> dict:
    """``marsnav deploy`` (lockstep, the shipped world and policy) as a process; its summary."""
    done = subprocess.run([sys.executable, "-m", "marsnav.cli", "deploy", "--out", str(out), "--workspace",
                           str(workspace), "--backend", backend, "--no-video"],
                          capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_lockstep_writes_the_same_log_on_an_idle_and_a_loaded_machine(workspace, tmp_path, backend) -> None:
    if backend == "physics":
        pytest.importorskip("mujoco", reason="the physics backend needs MuJoCo (pip install '.[sim]'); "
                                             "a slim install runs the kinematic backend only")
    idle = deploy(tmp_path / "idle", workspace, backend)
    with busy_cores(BUSY_LOOPS) as loops:
        loaded = deploy(tmp_path / "loaded", workspace, backend)
        assert all(loop.poll() is None for loop in loops), "a busy loop ended before the loaded run did"
    first, second = ((tmp_path / run / "rover_log.txt").read_bytes() for run in ("idle", "loaded"))
    assert first == second
    assert (idle["event"], idle["cycles"]) == (loaded["event"], loaded["cycles"]) == ("reached_target", idle["cycles"])
    rows = read_log(tmp_path / "idle" / "rover_log.txt")
    assert len(rows) == idle["cycles"] + 1 and not any(r.stale for r in rows)  # every cycle, and the arrival
    # Each row's obstacle data is the detector's answer to that row's pose (Float32 on the wire).
    config = SystemConfig()
    detector = ObstacleDetector(checked_scenario(str(DEFAULT_WORLD), config).boulders, config.env.boulder_radius_m)
    for row in rows:
        reading = detector.detect(row.x_m, row.y_m)
        assert row.obstacle_distance_m == float(np.float32(reading.distance_m)), row
        assert (row.obstacle_dx, row.obstacle_dy) == reading.direction, row
    for run in ("idle", "loaded"):
        result = json.loads((tmp_path / run / "sim_result.json").read_text())
        assert result["missing_commands"] == 0 and {s["reason"] for s in result["stops"]} <= {"controller"}
    results = [json.loads((tmp_path / run / "sim_result.json").read_text()) for run in ("idle", "loaded")]
    assert results[0]["trajectory"] == results[1]["trajectory"]
    assert results[0]["commands"] == results[1]["commands"]
