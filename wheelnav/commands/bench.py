"""``wheelnav bench NAME``: benchmarks that measure and print figures (never timed asserts in tests).

Each benchmark module offers ``add_arguments(parser)`` and ``measure(args) -> dict``, and may offer
``format_table(result) -> str``; ``--json`` prints the dict as JSON.
"""

from __future__ import annotations

import argparse
import importlib
import json

BENCHES: dict[str, tuple[str, str]] = {
    "nmea": ("train.benchmarks.nmea", "NMEA decoding throughput on the gpsd logs, clean and with garbage"),
    "localization": ("train.benchmarks.localization", "odometry, GPS, thesis EKF and improved EKF on a route"),
    "env": ("train.benchmarks.env", "SidewalkEnv steps/s vs bare physics, memory, 2-process scaling"),
    "curbs": ("train.benchmarks.curbs", "curb and drop-off detection on tilted-laser scans of pybullet worlds"),
    "slip": ("train.benchmarks.slip", "the pybullet chair's wheel slip in turns, by command pattern"),
    "shared": (
        "train.benchmarks.shared",
        "SharedControl-v0 (classical stack inside) vs Sidewalk-v0 steps/s, µs per tick by stage",
    ),
    "train": ("train.benchmarks.train_loop", "wheelnav train's loop: env steps/s and where its time goes"),
    "users": ("train.benchmarks.users", "the simulated user's perception and driving cost per 10 Hz tick"),
}


class _BenchParser(argparse.ArgumentParser):
    """A bench's sub-parser: imports the bench and registers its options only when it is chosen."""

    bench_module: str | None = None

    def parse_known_args(self, args=None, namespace=None):
        if self.bench_module is not None:
            module_name, self.bench_module = self.bench_module, None
            importlib.import_module(module_name).add_arguments(self)
        return super().parse_known_args(args, namespace)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", required=True, metavar="BENCH", parser_class=_BenchParser)
    for name, (module_name, help_text) in BENCHES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print the result as JSON")
        p.bench_module = module_name


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(BENCHES[args.bench][0])
    result = module.measure(args)
    if args.json:
        print(json.dumps(result, indent=2))
    elif hasattr(module, "format_table"):
        print(module.format_table(result))
    else:
        for key, value in result.items():
            print(f"{key:32s} {value}")
    return 0
