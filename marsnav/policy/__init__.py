"""The learned policy: training (``train``), export to numpy (``export``) and loading.

Importing this package is cheap and torch-free: ``load_policy`` on an exported ``.npz`` needs
numpy only; training and ``.zip`` loading import torch and SB3 when they are used.
"""

from marsnav.policy.loading import NumpyMLPPolicy, PolicyFileError, SB3Policy, load_policy

__all__ = ["NumpyMLPPolicy", "PolicyFileError", "SB3Policy", "load_policy"]
