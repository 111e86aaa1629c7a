"""``wheelnav`` entry point: a thin dispatcher that imports each subcommand only when it is used.

A user's mistake (a :class:`WheelnavError`) prints one line on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from classic.errors import WheelnavError
from train.threads import default_to_one_thread

default_to_one_thread()  # before any command imports numpy: the parallelism is processes (train.threads)

# name -> (module implementing add_arguments/run, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("wheelnav.commands.demo", "run the main job on the bundled inputs"),
    "route": ("wheelnav.commands.route", "read a GPX route: points, segments, turns, sidewalk offset"),
    "nmea": ("wheelnav.commands.nmea", "decode an NMEA log, stdin or serial port into GPS fixes"),
    "sim": ("wheelnav.commands.sim", "run one simulated episode: show or record it, print a summary"),
    "bench": ("wheelnav.commands.bench", "benchmarks that print figures (nmea, localization, env, curbs, slip)"),
    "evaluate": ("wheelnav.commands.evaluate", "controllers on the same seeded episodes: metrics, CIs"),
    "compare": ("wheelnav.commands.compare", "pair controllers by seed: ratio of events per km, sign tests"),
    "power": ("wheelnav.commands.power", "odds of passing the safety test (paired ratio ≤ ½, upper end < 1)"),
    "aggregate": ("wheelnav.commands.aggregate", "training seeds as one figure: IQM, intervals, the median seed"),
    "deploy": ("wheelnav.commands.deploy", "run the 10 Hz loop on the chair's devices, log it in MCAP"),
    "replay": ("wheelnav.commands.replay", "re-run a controller on a deploy log, compare the commands"),
    "virtual-chair": ("wheelnav.commands.virtual_chair", "the simulator behind ptys that speak the devices"),
    "train": ("wheelnav.commands.train", "train the residual shared-control policy (PPO, SubprocVecEnv)"),
    "export": ("wheelnav.commands.export", "export a trained policy to ONNX for chairs without torch"),
}


def build_parser(argv: list[str]) -> tuple[argparse.ArgumentParser, str | None]:
    parser = argparse.ArgumentParser(prog="wheelnav", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, description=help_text)
    chosen = next((a for a in argv if not a.startswith("-")), None)
    if chosen in COMMANDS:
        module = importlib.import_module(COMMANDS[chosen][0])
        module.add_arguments(sub.choices[chosen])
        return parser, chosen
    return parser, None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser, _chosen = build_parser(argv)
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    module = importlib.import_module(COMMANDS[args.command][0])
    try:
        return int(module.run(args) or 0)
    except WheelnavError as exc:
        print(f"wheelnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wheelnav {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of our output went away (`wheelnav nmea LOG --json | head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
