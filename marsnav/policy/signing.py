"""Ed25519 signatures of exported policies: who made a policy file, which its seal cannot say.

A policy's integrity record (:func:`marsnav.policy.loading.seal`) is an unkeyed SHA-256: it
detects corruption and edits made without re-sealing, but anyone who edits the metadata can
re-seal it, so it proves nothing about authorship. A signature does, for whoever holds the key:

* ``marsnav keygen --out KEY`` writes the private key ``KEY`` (PEM, PKCS#8, unencrypted, mode
  0600: keep it off the rover and out of the repository) and the public key ``KEY.pub`` (PEM,
  SubjectPublicKeyInfo);
* ``marsnav export MODEL.zip --sign KEY`` adds the metadata field ``signature``:
  ``{"scheme": "ed25519", "key_id": SHA-256 of the raw 32-byte public key (hex), "value":
  base64 of the Ed25519 signature}`` over :data:`SIGNED_PREFIX` followed by the canonical JSON
  (sorted keys, no spaces) of the sealed metadata without ``signature``. The sealed metadata holds
  the weights' SHA-256 and every section's, so the signature covers the weights too (the loader
  checks the weights against that hash first). Only an exported ``.npz`` carries one: an SB3
  ``.zip`` is unsigned.
* Trusted keys: ``--trusted-key FILE`` (repeatable) on every command that loads a policy
  (``sim``, ``deploy``, ``evaluate``, ``verify``), the environment variable
  :data:`TRUSTED_KEYS_ENV` (public key files separated by ``os.pathsep``), and the
  ``motion_command`` node's parameter ``trusted_keys`` (the same form); the keys in effect are
  all of them. With none configured a policy is checked against its seal only. With any, a
  policy that is unsigned, signed by another key, or edited after signing (re-sealed or not) is
  refused in one line, ``policy file refused: ...`` (exit 1).

``cryptography`` (the extra ``sign``) is imported here only, and only to sign, to make a key or
when trusted keys are configured: the slim install loads policies without it.
"""

from __future__ import annotations

import argparse
import base64
import binascii
import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marsnav.policy.file_format import INTEGRITY, SIGNATURE, PolicyFileError

TRUSTED_KEYS_ENV = "MARSNAV_TRUSTED_KEYS"
"""Public key files (``os.pathsep``-separated) whose signatures a policy must carry."""
SCHEME = "ed25519"
SIGNED_PREFIX = b"marsnav-policy-signature/1\n"
"""What the signed bytes start with, so that a marsnav signature means nothing elsewhere."""
PUBLIC_SUFFIX = ".pub"
SIGN_ADVICE = "install it with pip install 'marsnav[sign]'"


class UntrustedPolicyError(PolicyFileError):
    """A policy the configured trusted keys do not vouch for (its message starts ``policy file
    refused:``)."""


class KeyFileError(ValueError):
    """A key file that cannot be used (missing permissions, wrong kind, not PEM)."""


def _crypto() -> tuple[Any, Any, type[Exception]]:
    """``cryptography``'s serialization and ed25519 modules and its ``InvalidSignature``, or a
    ``ModuleNotFoundError`` naming the extra that brings them (:func:`marsnav.cli.failure_exit`
    says so in one line): the one import of cryptography, an optional dependency."""
    try:
        from cryptography.exceptions import InvalidSignature
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric import ed25519
    except ImportError:
        raise ModuleNotFoundError("policy signatures (trusted keys, --sign, keygen) need the cryptography "
                                  f"package, which the slim install leaves out; {SIGN_ADVICE}",
                                  name="cryptography") from None
    return serialization, ed25519, InvalidSignature


@dataclass(frozen=True)
class PublicKey:
    """An Ed25519 public key (its raw 32 bytes) and the file it came from."""

    raw: bytes
    source: str

    @property
    def key_id(self) -> str:
        """SHA-256 of the raw key, hex: what a signature names its key by."""
        return hashlib.sha256(self.raw).hexdigest()

    @property
    def short_id(self) -> str:
        return self.key_id[:16]


def public_key_path(private_key: str | os.PathLike[str]) -> Path:
    """Where ``marsnav keygen`` writes the public key of ``private_key``: ``KEY.pub``."""
    path = Path(private_key)
    return path.with_name(path.name + PUBLIC_SUFFIX)


def _raw_public(key: Any) -> bytes:
    serialization, _, _ = _crypto()
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def read_public_key(path: str | os.PathLike[str]) -> PublicKey:
    """The Ed25519 public key in the PEM file ``path`` (``KEY.pub`` of ``marsnav keygen``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"trusted key {path} does not exist (from --trusted-key, {TRUSTED_KEYS_ENV} "
                                "or the node's trusted_keys); give the KEY.pub `marsnav keygen` wrote")
    serialization, ed25519, _ = _crypto()
    try:
        key = serialization.load_pem_public_key(path.read_bytes())
    except Exception as error:  # noqa: BLE001 - ValueError, UnsupportedAlgorithm, ...: one line
        raise KeyFileError(f"trusted key {path} is not a PEM public key ({type(error).__name__}); give the "
                           "KEY.pub `marsnav keygen` wrote") from None
    if not isinstance(key, ed25519.Ed25519PublicKey):
        raise KeyFileError(f"trusted key {path} is a {type(key).__name__}, not an Ed25519 public key; give "
                           "the KEY.pub `marsnav keygen` wrote")
    return PublicKey(_raw_public(key), str(path))


def read_private_key(path: str | os.PathLike[str]) -> Any:
    """The Ed25519 private key in the PEM file ``path``; refused if others may read it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"private key {path} does not exist; make one with `marsnav keygen --out {path}`")
    mode = path.stat().st_mode & 0o777
    if mode & 0o077:
        raise KeyFileError(f"private key {path} can be read by others (mode {mode:04o}); restrict it with "
                           f"chmod 600 {path}")
    serialization, ed25519, _ = _crypto()
    try:
        key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    except TypeError:
        raise KeyFileError(f"private key {path} is encrypted; marsnav signs with an unencrypted key kept "
                           "private by its mode 0600 (`marsnav keygen`)") from None
    except Exception as error:  # noqa: BLE001 - ValueError, UnsupportedAlgorithm, ...: one line
        raise KeyFileError(f"private key {path} is not a PEM private key ({type(error).__name__}); give the "
                           "KEY `marsnav keygen` wrote") from None
    if not isinstance(key, ed25519.Ed25519PrivateKey):
        raise KeyFileError(f"private key {path} is a {type(key).__name__}, not an Ed25519 key; make one with "
                           "`marsnav keygen`")
    return key


def public_key_of(private_key: Any, source: str = "the signing key") -> PublicKey:
    return PublicKey(_raw_public(private_key.public_key()), source)


def _write_new(path: Path, data: bytes, mode: int) -> None:
    """Write a file that must not exist yet, with exactly ``mode`` (whatever the umask)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    try:
        os.fchmod(fd, mode)
        os.write(fd, data)
    finally:
        os.close(fd)


def generate_key(private_key: str | os.PathLike[str]) -> PublicKey:
    """Write a new Ed25519 key pair: ``private_key`` (PEM PKCS#8, mode 0600) and its
    :func:`public_key_path` (PEM, mode 0644). Neither may exist (``FileExistsError``)."""
    serialization, ed25519, _ = _crypto()
    path, public = Path(private_key), public_key_path(private_key)
    for existing in (path, public):
        if existing.exists() or existing.is_symlink():
            raise FileExistsError(f"{existing} exists; keygen never overwrites a key: choose another name")
    key = ed25519.Ed25519PrivateKey.generate()
    _write_new(path, key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()), 0o600)
    try:
        _write_new(public, key.public_key().public_bytes(serialization.Encoding.PEM,
                                                         serialization.PublicFormat.SubjectPublicKeyInfo), 0o644)
    except BaseException:
        path.unlink()
        raise
    return public_key_of(key, str(public))


def signed_message(metadata: Mapping[str, Any]) -> bytes:
    """The bytes a policy's signature is over: :data:`SIGNED_PREFIX` and the canonical JSON of
    the metadata without ``signature``."""
    body = {k: v for k, v in metadata.items() if k != SIGNATURE}
    return SIGNED_PREFIX + json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")


def sign_metadata(metadata: Mapping[str, Any], private_key: Any) -> dict[str, Any]:
    """``metadata`` (sealed) with the ``signature`` of ``private_key`` (:func:`read_private_key`)."""
    if INTEGRITY not in metadata:
        raise ValueError("seal the metadata (marsnav.policy.loading.seal) before signing it")
    body = {k: v for k, v in metadata.items() if k != SIGNATURE}
    value = private_key.sign(signed_message(body))
    return {**body, SIGNATURE: {"scheme": SCHEME, "key_id": public_key_of(private_key).key_id,
                                "value": base64.b64encode(value).decode("ascii")}}


def check_signature(metadata: Mapping[str, Any], keys: Sequence[PublicKey], where: str) -> PublicKey:
    """The trusted key in ``keys`` whose valid signature ``metadata`` carries, or
    :class:`UntrustedPolicyError` saying why not. ``metadata`` must be checked against its
    weights first (:func:`marsnav.policy.loading.check_metadata`, which every loader runs)."""
    trusted = ", ".join(key.short_id for key in keys) or "none"
    signature = metadata.get(SIGNATURE)
    if signature is None:
        raise UntrustedPolicyError(
            f"policy file refused: {where} is not signed, but trusted keys are configured ({trusted}; "
            f"--trusted-key, {TRUSTED_KEYS_ENV}); use a policy exported with `marsnav export MODEL.zip "
            "--sign KEY` by the holder of a trusted key (an edited and re-sealed policy loses its signature)")
    if signature.get("scheme") != SCHEME:
        raise UntrustedPolicyError(f"policy file refused: {where} is signed with the scheme "
                                   f"{signature.get('scheme')!r}; marsnav accepts {SCHEME} signatures only")
    key = next((k for k in keys if k.key_id == signature.get("key_id")), None)
    if key is None:
        raise UntrustedPolicyError(
            f"policy file refused: {where} is signed by key {str(signature.get('key_id'))[:16]}, which is "
            f"not a trusted key ({trusted}); add its public key with --trusted-key if you trust its signer")
    try:
        value = base64.b64decode(signature.get("value", ""), validate=True)
    except (binascii.Error, ValueError):
        raise UntrustedPolicyError(f"policy file refused: {where}: its signature is not base64") from None
    _, ed25519, InvalidSignature = _crypto()  # noqa: N806 - cryptography's class
    try:
        ed25519.Ed25519PublicKey.from_public_bytes(key.raw).verify(value, signed_message(metadata))
    except InvalidSignature:
        raise UntrustedPolicyError(
            f"policy file refused: {where}: its signature by trusted key {key.short_id} does not verify: the "
            "metadata or the weights changed after signing (the SHA-256 seal is unkeyed, anyone can "
            "re-seal an edit; only the key's holder can sign); use the file as its signer exported it") from None
    return key


def require_trusted(metadata: Mapping[str, Any], key_files: Sequence[str | os.PathLike[str]],
                    where: str) -> str | None:
    """The id of the key in ``key_files`` that signed ``metadata`` (None when no key file is
    given: nothing to check); :class:`UntrustedPolicyError` otherwise (see the module docstring)."""
    if not key_files:
        return None
    return check_signature(metadata, [read_public_key(path) for path in key_files], where).key_id


# -- where the trusted keys come from --------------------------------------------------------
def split_key_list(text: str) -> tuple[Path, ...]:
    """Key files in the ``os.pathsep``-separated form of :data:`TRUSTED_KEYS_ENV`."""
    return tuple(Path(part) for part in text.split(os.pathsep) if part.strip())


def configured_keys(flags: Sequence[str | os.PathLike[str]] = (),
                    environ: Mapping[str, str] | None = None) -> tuple[Path, ...]:
    """The trusted key files in effect: ``flags`` (``--trusted-key``) and those of
    :data:`TRUSTED_KEYS_ENV` in ``environ`` (default ``os.environ``), each once."""
    env = os.environ if environ is None else environ
    keys: dict[str, Path] = {}
    for path in (*map(Path, flags), *split_key_list(env.get(TRUSTED_KEYS_ENV, ""))):
        keys.setdefault(str(path), path)
    return tuple(keys.values())


def add_trust_arguments(parser: argparse.ArgumentParser) -> None:
    """``--trusted-key FILE`` (repeatable) for a command that loads a policy."""
    parser.add_argument("--trusted-key", dest="trusted_keys", action="append", type=Path, default=[],
                        metavar="FILE",
                        help=f"public key (KEY.pub of `marsnav keygen`) a policy must be signed by; "
                             f"repeatable, added to ${TRUSTED_KEYS_ENV}. Without any, a policy is checked "
                             "against its SHA-256 seal only, which detects corruption, not authorship")


def trusted_keys_of(args: argparse.Namespace) -> tuple[Path, ...]:
    """The trusted key files of a command line (:func:`add_trust_arguments`) and the environment."""
    return configured_keys(getattr(args, "trusted_keys", None) or ())


def node_environment(keys: Sequence[str | os.PathLike[str]]) -> dict[str, str] | None:
    """The environment for processes that load the policy again (the ROS nodes of ``marsnav
    deploy``): ``os.environ`` with :data:`TRUSTED_KEYS_ENV` naming ``keys`` (None: no keys,
    ``os.environ`` as it is)."""
    if not keys:
        return None
    return {**os.environ, TRUSTED_KEYS_ENV: os.pathsep.join(str(Path(k).resolve()) for k in keys)}
