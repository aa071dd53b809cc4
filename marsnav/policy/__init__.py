"""The learned policy: training (``train``), export to numpy (``export``) and loading.

Importing this package is cheap and torch-free: ``load_policy`` on an exported ``.npz`` needs
numpy only; training imports torch and SB3, and ``.zip`` loading torch (for ``policy.pth``'s
tensors), when they are used. No file a user hands in is ever unpickled.
"""

from marsnav.policy.loading import NumpyMLPPolicy, PolicyFileError, load_policy

__all__ = ["NumpyMLPPolicy", "PolicyFileError", "load_policy"]
