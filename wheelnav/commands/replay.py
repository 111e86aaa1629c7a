"""``wheelnav replay LOG [--controller NAME] [--policy PATH] [--json] [--strict]``.

Re-runs a controller (by default the logged one) on the frames of a ``wheelnav deploy`` MCAP log and
compares its commands with the logged ones, bit for bit; the logged safety decisions are re-applied
through a fresh limiter and compared with what was sent. A truncated log (crash) is replayed up to
its last intact chunk.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from deploy.runtime import CONTROLLERS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="MCAP log written by wheelnav deploy")
    parser.add_argument(
        "--controller", choices=sorted(CONTROLLERS), help="controller to re-run (default: the logged one)"
    )
    parser.add_argument("--policy", help="model file of a learned policy")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    parser.add_argument("--strict", action="store_true", help="exit 1 if any command differs")


def run(args: argparse.Namespace) -> int:
    from deploy.log import read_log
    from deploy.runtime import replay

    contents = read_log(args.log)
    result = replay(contents, args.controller, args.policy)
    if args.json:
        print(json.dumps(dataclasses.asdict(result), indent=2))
    else:
        same = result.raw_mismatches == 0 and result.sent_mismatches == 0
        print(
            f"{args.log}: {result.ticks} ticks replayed with {result.controller}"
            f"{' (log truncated: read up to its last intact chunk)' if result.truncated else ''}"
        )
        print(
            f"controller commands differing: {result.raw_mismatches}  "
            f"(max |dv| {result.max_abs_dv_m_s:.3g} m/s, max |dw| {result.max_abs_domega_rad_s:.3g} rad/s)"
        )
        print(f"sent commands differing: {result.sent_mismatches}")
        print("identical to the log, bit for bit" if same else f"first difference: {result.first_mismatch}")
    if args.strict and (result.raw_mismatches or result.sent_mismatches):
        return 1
    return 0
