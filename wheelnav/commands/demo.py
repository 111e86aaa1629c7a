"""``wheelnav demo``: the main job on the bundled inputs, one step after another.

1. the thesis square route (GPX, tests 2-3 of §3.8): points, segments, turns, total length;
2. the same route transposed onto the right sidewalk (§2.17);
3. a GPS 18 5Hz NMEA log of a walk around it (simulated, bundled): epochs, fixes, rejects, HDOP/EPE;
4. localisation on that square: odometry, raw GPS, bias subtraction, thesis EKF, improved EKF (plots);
5. the pybullet chair driving the square with the classical stack and a cooperative user (a GIF);
6. a short classical-vs-learned evaluation with impaired (held-out) users on the square and a city
   block (the table, trajectory figures and a comparison chart).

Figures and the GIF go to ``--out`` (default ``out/demo``).

Each step is the subcommand a user would type; the demo prints the command before its output.
"""

from __future__ import annotations

import argparse
from importlib import resources
from pathlib import Path

from wheelnav import cli


def _data(name: str) -> str:
    return str(resources.files("wheelnav") / "data" / name)


def demo_steps(out: str = "out/demo") -> list[list[str]]:
    """The subcommand argument lists the demo runs, in order; figures go under ``out``."""
    square = _data("thesis_square.gpx")
    return [
        ["route", square],
        ["route", square, "--side", "right", "--offset", "4.0"],
        ["nmea", _data("thesis_square_gps18.nmea")],
        ["bench", "localization", "--route", "thesis-square", "--seeds", "3", "--plots", f"{out}/localization"],
        [
            "sim",
            "--scenario",
            "thesis-square",
            "--controller",
            "classical",
            "--seed",
            "0",
            "--camera",
            "top",
            "--frame-every",
            "10",
            "--gif",
            f"{out}/thesis_square_classical.gif",
        ],
        [
            "evaluate",
            "--controllers",
            "classical,learned",
            "--scenarios",
            "thesis-square,city",
            "--users",
            "impaired",
            "--episodes",
            "1",
            "--workers",
            "2",
            "--plots",
            f"{out}/evaluation",
        ],
    ]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--list", action="store_true", help="print the demo's commands without running them")
    parser.add_argument("--out", default="out/demo", help="directory for figures and the GIF (default out/demo)")


def run(args: argparse.Namespace) -> int:
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for step in demo_steps(args.out):
        print(f"\n$ wheelnav {' '.join(step)}", flush=True)
        if args.list:
            continue
        status = cli.main(step)
        if status != 0:
            return status
    return 0
