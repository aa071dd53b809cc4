"""``marsnav keygen --out KEY``: a new Ed25519 key pair for signing exported policies.

Writes ``KEY``, the private key (PEM, PKCS#8, unencrypted, mode 0600: keep it on the machine that
exports policies, never in the repository or on the rover), and ``KEY.pub``, the public key (PEM),
which ``--trusted-key`` (or ``MARSNAV_TRUSTED_KEYS``) names wherever policies are loaded. Prints
one JSON line: both paths and the key id (SHA-256 of the raw public key, what signatures name).
Neither file may exist: a key is never overwritten (exit 2). Needs the extra ``sign``
(``cryptography``). See :mod:`marsnav.policy.signing`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.cli import UsageError, output_file
from marsnav.policy.signing import generate_key, public_key_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="KEY",
                        help="the private key to write (mode 0600); the public key goes to KEY.pub")


def run(args: argparse.Namespace) -> int:
    output_file(args.out)
    try:
        key = generate_key(args.out)
    except FileExistsError as error:
        raise UsageError(f"--out {args.out}: {error}") from None
    print(json.dumps({"private_key": str(args.out), "public_key": str(public_key_path(args.out)),
                      "key_id": key.key_id}))
    return 0
