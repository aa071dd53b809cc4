"""Test configuration: a deterministic hypothesis profile for noisy CI machines."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "osmesa")

from hypothesis import HealthCheck, settings  # noqa: E402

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
