"""The policy a deployed rover runs: the classical baseline, or an exported ``.npz`` policy
(:func:`load_deployed_policy`; never a pickle)."""

from __future__ import annotations

from pathlib import Path

from marsnav.controllers.nominal import StraightLinePolicy
from marsnav.interfaces import Policy
from marsnav.policy.loading import load_npz

STRAIGHT_LINE = "straight_line"
"""The ``policy`` parameter value of the classical baseline (no model file)."""


def load_deployed_policy(spec: str) -> Policy:
    """``straight_line`` (the classical baseline) or the path of an exported ``.npz`` policy
    (weights loaded without pickle, SHA-256 checked against its metadata)."""
    if spec == STRAIGHT_LINE:
        return StraightLinePolicy()
    path = Path(spec)
    if path.suffix != ".npz":
        # The deployed path never unpickles (an SB3 .zip can run code on load).
        raise ValueError(f"policy {path}: the deployed rover loads only exported .npz policies; "
                         "convert it with `marsnav export`")
    return load_npz(path)
