"""``wheelnav export --onnx``: a trained residual policy (SB3 .zip) as ONNX, checked against torch."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--onnx", action="store_true", required=True, help="export to ONNX (the only format)")
    parser.add_argument(
        "--model",
        default=None,
        metavar="PATH.zip",
        help="SB3 model (default: the shipped policies/pretrained/residual_ppo.zip)",
    )
    parser.add_argument("--out", default=None, metavar="PATH.onnx", help="output (default: beside the model)")
    parser.add_argument("--atol", type=float, default=1e-5, help="largest |onnx - torch| accepted (1e-5)")


def run(args: argparse.Namespace) -> int:
    from policies.learned import DEFAULT_MODEL
    from train.export import export_onnx

    model = Path(args.model) if args.model else DEFAULT_MODEL
    out = Path(args.out) if args.out else model.with_suffix(".onnx")
    res = export_onnx(model, out, atol=args.atol)
    print(json.dumps(res, indent=2))
    return 0
