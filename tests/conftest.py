"""Test configuration: a deterministic hypothesis profile for noisy CI machines, one colcon
workspace for the ROS tests, quick Fast DDS discovery for the graphs they start and one BLAS
thread in every process they start."""

import importlib.metadata
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "osmesa")
# The xdist workers already keep every core busy: each process the tests start (nodes, deploys,
# trainings, the CLI) loads OpenBLAS with one thread instead of one per core, 0.1 s less CPU at
# each start. The numbers stay the same (OpenBLAS shares a matrix product out by rows and columns,
# not along its sums), and the retraining tests check the shipped weights bit for bit under it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _fast_dds_profile_variable() -> str:
    """Fast DDS 3 (Kilted) reads FASTDDS_DEFAULT_PROFILES_FILE and warns on the old name, which
    Fast DDS 2 (Jazzy) still needs."""
    try:
        importlib.metadata.distribution("ros-fastdds")
    except importlib.metadata.PackageNotFoundError:
        return "FASTRTPS_DEFAULT_PROFILES_FILE"
    return "FASTDDS_DEFAULT_PROFILES_FILE"


# Every node, deployment and probe the tests start inherits it (tests/fastdds_discovery.xml): by
# default a participant started more than half a second after its peers waits up to 3 s to be
# matched, seconds of idle wall time per graph.
os.environ.setdefault(_fast_dds_profile_variable(), str(Path(__file__).with_name("fastdds_discovery.xml")))

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

from marsnav.deploy.graph import build_workspace  # noqa: E402

settings.register_profile(
    "ci",
    deadline=None,
    derandomize=True,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("dev", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_collection_modifyitems(config, items) -> None:  # noqa: ANN001 - pytest's hook
    """The ``long`` tests first (a stable sort): under xdist a minute-long test that starts last
    keeps one worker busy after the other has finished."""
    items.sort(key=lambda item: item.get_closest_marker("long") is None)


@pytest.fixture(scope="session")
def ros_workspace(tmp_path_factory) -> Path:
    """The colcon workspace of every ROS test of the run (nothing writes to it but the build). It
    sits above the xdist workers' own temp dirs, so the first worker builds it and the other one
    waits for that build (``build_workspace`` locks the workspace) and reuses it."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    workspace = root / "ros_ws"
    build_workspace(workspace)
    return workspace
