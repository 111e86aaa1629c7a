"""``wheelnav virtual-chair [--scenario NAME] [--user PRESET] [--seed S] [--dir DIR] [--faults FILE]``.

Runs the simulator in real time behind three pseudo-terminals that speak the chair's device protocols
(NMEA GPS, SICK LMS telegrams, RoboteQ ASCII: deploy.virtual.chair) and writes ``DIR/chair.yaml``
pointing at them; in another terminal ``wheelnav deploy --config DIR/chair.yaml`` drives it.
Ctrl-C, SIGTERM or ``--duration`` ends it with a one-line summary (``--json``: JSON).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import tempfile
import threading


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="thesis-square", help="scenario name or FILE.gpx/FILE.yaml")
    parser.add_argument("--user", default=None, help="simulated user preset (default: the scenario's)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--dir", default=None, help="where the ptys, chair.yaml, logs go (default: temp)")
    parser.add_argument(
        "--mode",
        default="autonomous",
        choices=("autonomous", "semi_autonomous", "manual"),
        help="the classical controller's mode written into chair.yaml",
    )
    parser.add_argument("--controller", default="classical", help="controller.name written into chair.yaml")
    parser.add_argument("--faults", default=None, help="faults file ({kind, at_s, duration_s, params})")
    parser.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: run)")
    parser.add_argument("--json", action="store_true", help="print the end summary as JSON")


def run(args: argparse.Namespace) -> int:
    from deploy.virtual.chair import VirtualChair
    from deploy.virtual.faults import load_faults

    faults = load_faults(args.faults) if args.faults else []
    directory = args.dir or tempfile.mkdtemp(prefix="wheelnav-virtual-")
    chair = VirtualChair(directory, args.scenario, args.user, args.seed, args.mode, faults)
    stop = threading.Event()
    try:
        path = chair.write_config(args.controller)
        print(f"chair.yaml: {path}", flush=True)
        for name, link in chair.links.items():
            print(f"{name:5s}: {link.path} -> {link.slave_name}", flush=True)
        print(f"run: wheelnav deploy --config {path}", flush=True)
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        with contextlib.suppress(KeyboardInterrupt):
            chair.run_realtime(args.duration, stop)
        summary = chair.summary()
    finally:
        chair.close()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"physics ticks {summary['physics_ticks']} (overruns {summary['physics_overruns']}), "
            f"driven {summary['distance_m']:.1f} m, reached goal {summary['reached_goal']}, "
            f"falls {summary['falls']}"
        )
    return 0
