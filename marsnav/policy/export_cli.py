"""``marsnav export MODEL.zip [--out POLICY.npz] [--sign KEY]``: the torch-free deployment form of a policy.

Writes ``POLICY.npz`` (the actor's weights, plain arrays) and ``POLICY.json`` (architecture,
observation features, action post-processing, the system configuration it was trained with,
SHA-256 of the weights and of every metadata section), after checking the numpy network against
SB3 on 10,000 random observations. The zip is read without unpickling. The SHA-256 seal detects
corruption, not authorship (anyone can re-seal an edit); ``--sign KEY`` (a private key of
``marsnav keygen``, extra ``sign``) adds an Ed25519 signature over the sealed metadata, which
``--trusted-key KEY.pub`` checks wherever the policy is loaded (:mod:`marsnav.policy.signing`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marsnav.cli import non_negative_int, output_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, help="SB3 .zip written by `marsnav train`")
    parser.add_argument("--out", type=Path, default=None,
                        help="the .npz to write (default: beside the model, same name)")
    parser.add_argument("--check-samples", type=non_negative_int, default=10_000,
                        help="random observations on which numpy must match SB3 within 1e-5")
    parser.add_argument("--sign", type=Path, default=None, metavar="KEY",
                        help="sign the export with this Ed25519 private key (`marsnav keygen`); "
                             "default: unsigned")


def run(args: argparse.Namespace) -> int:
    from marsnav.policy.export import export_policy

    if not args.model.is_file():
        raise FileNotFoundError(f"SB3 model {args.model} does not exist; train one with `marsnav train`")
    out = output_file(args.out if args.out is not None else args.model.with_suffix(".npz"),
                      suffix=".npz")
    metadata = export_policy(args.model, out, check_samples=args.check_samples, sign_key=args.sign)
    signature = metadata.get("signature")
    print(json.dumps({"weights": str(out), "metadata": str(out.with_suffix(".json")),
                      "weights_sha256": metadata["integrity"]["weights_sha256"],
                      "max_abs_error": metadata["export_check"]["max_abs_error"],
                      "signed_by": signature["key_id"] if signature else None}))
    return 0
