"""``wheelnav demo``: the main job on the bundled inputs, one step after another, in a few minutes.

1. the thesis square route (GPX, tests 2-3 of §3.8): points, segments, turns, total length;
2. the same route transposed onto the right sidewalk (§2.17);
3. a GPS 18 5Hz NMEA log of a walk around it (simulated, bundled): epochs, fixes, rejects, HDOP/EPE;
4. localisation on that square: odometry, raw GPS, bias subtraction, thesis EKF, improved EKF (plots);
5. the pybullet chair driving the square with the classical stack and a cooperative user;
6. a held-out impaired user on a city block, driven by the classical stack and then by the learned
   residual: the same episode (seed 23) for both;
7. the classical-vs-learned table over 200 held-out impaired episodes each, read from the stored
   per-episode records in ``docs/records/`` (not re-run: that takes hours here), paired by seed.

Steps 5-6 write 800 × 600 top-down GIFs (``wheelnav sim --camera map``: the route, the laser's hits, the
detected edges and which source drives, stick, navigator or reflex) to ``--out`` (default ``out/demo``).

Each step is the subcommand a user would type; the demo prints the command before its output.
"""

from __future__ import annotations

import argparse
import glob
import os
from importlib import resources
from pathlib import Path

from classic.errors import ConfigError
from wheelnav import cli

RECORDS = Path(__file__).resolve().parents[2] / "docs" / "records"
"""The stored evaluation records of the repository (docs/records/README.md says how each was made)."""

CITY_SEED = 23
"""The city episode shown: a held-out user with lag, drift, inattention, tremor and dropouts whose
episode both controllers finish, with reflexes acting (docs/records/2026-12-23_impaired_city_*.jsonl)."""


def _data(name: str) -> str:
    return str(resources.files("wheelnav") / "data" / name)


def _map_run(scenario: str, user: str, controller: str, seed: int, every: int, gif: str) -> list[str]:
    return [
        "sim",
        "--scenario",
        scenario,
        "--user",
        user,
        "--controller",
        controller,
        "--seed",
        str(seed),
        "--camera",
        "map",
        "--frame-every",
        str(every),
        "--gif",
        gif,
    ]


def impaired_city_records(records: Path = RECORDS) -> list[str]:
    """The stored 200-episode impaired city records of the stack, blend and the shipped model."""
    files = sorted(glob.glob(str(records / "2026-12-23_impaired_city_*.jsonl")))
    if not files:
        raise ConfigError(f"no stored records in {records} (the demo reads them from a clone of the repository)")
    return [os.path.relpath(f) if not os.path.relpath(f).startswith("..") else f for f in files]


def demo_steps(out: str = "out/demo", records: Path = RECORDS) -> list[tuple[str, list[str]]]:
    """The demo's steps in order: (what it shows, the subcommand's argument list); files go under ``out``."""
    square = _data("thesis_square.gpx")
    city = f"city seed {CITY_SEED}, a held-out impaired user"
    return [
        ("the thesis square route (GPX)", ["route", square]),
        ("the route transposed onto the right sidewalk", ["route", square, "--side", "right", "--offset", "4.0"]),
        ("a GPS 18 NMEA log of a walk round it", ["nmea", _data("thesis_square_gps18.nmea")]),
        (
            "localisation on the square, five localisers on the same samples",
            ["bench", "localization", "--route", "thesis-square", "--seeds", "3", "--plots", f"{out}/localization"],
        ),
        (
            "the classical stack drives the thesis square (test 3), cooperative user",
            _map_run("thesis-square", "cooperative", "classical", 0, 10, f"{out}/thesis_square_classical.gif"),
        ),
        (
            f"{city}: the classical stack",
            _map_run("city", "heldout", "classical", CITY_SEED, 5, f"{out}/city_impaired_classical.gif"),
        ),
        (
            f"{city}: the learned residual (shipped model, shield on)",
            _map_run("city", "heldout", "learned", CITY_SEED, 5, f"{out}/city_impaired_learned.gif"),
        ),
        (
            "classical vs learned on 200 held-out impaired city episodes each: from the stored records in "
            "docs/records/ (measured 2026-12-23 under the previous simulated users, not re-run here), paired by seed",
            ["compare", "--summary", "--reference", "classical", *impaired_city_records(records)],
        ),
    ]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--list", action="store_true", help="print the demo's commands without running them")
    parser.add_argument("--out", default="out/demo", help="directory for figures and GIFs (default out/demo)")


def run(args: argparse.Namespace) -> int:
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for note, step in demo_steps(args.out):
        print(f"\n# {note}\n$ wheelnav {' '.join(step)}", flush=True)
        if args.list:
            continue
        status = cli.main(step)
        if status != 0:
            return status
    print(f"\nfigures and GIFs are in {args.out}/")
    return 0
