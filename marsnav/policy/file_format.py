"""What the loader and the signer both know of a policy file: the metadata keys outside the seal,
and the error a file that cannot be used raises."""

INTEGRITY = "integrity"
"""The metadata's SHA-256 seal over its sections and the weights (:mod:`marsnav.policy.loading`)."""
SIGNATURE = "signature"
"""The optional Ed25519 signature (:mod:`marsnav.policy.signing`): added after sealing, over the
sealed metadata, so it is not one of the sealed sections."""


class PolicyFileError(ValueError):
    """A policy file is missing a part, corrupt, or does not match its metadata."""
