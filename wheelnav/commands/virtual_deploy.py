"""The ``--virtual`` mode of ``wheelnav deploy`` (deploy.virtual.run): the virtual chair and the runtime in
one command, with an optional faults file; prints ticks, deadline misses, tick p99, goal, falls, the
measured reaction to each fault and the log.

``wheelnav deploy --virtual [--scenario NAME] [--user PRESET] [--seed S] [--duration S] [--faults FILE]
[--controller classical|learned] [--profile easy|hostile] [--lockstep] [--json]``
"""

from __future__ import annotations

import argparse
import json
import tempfile


def add_virtual_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("virtual chair (--virtual)")
    g.add_argument("--virtual", action="store_true", help="run against the virtual chair (ptys)")
    g.add_argument("--scenario", default="thesis-square", help="scenario name or FILE.gpx/FILE.yaml")
    g.add_argument("--user", default=None, help="simulated user preset (default: the scenario's)")
    g.add_argument("--seed", type=int, default=0, help="episode seed")
    g.add_argument("--faults", default=None, help="faults file ({kind, at_s, duration_s, params} list)")
    g.add_argument(
        "--mode",
        default="autonomous",
        choices=("autonomous", "semi_autonomous", "manual"),
        help="the classical controller's mode",
    )
    g.add_argument(
        "--lockstep",
        action="store_true",
        help="step the chair from the runtime's simulated clock (deterministic, fast)",
    )
    g.add_argument(
        "--profile",
        default="easy",
        choices=("easy", "hostile"),
        help="how hard the virtual devices are to please (deploy.virtual.profile)",
    )
    g.add_argument("--dir", default=None, help="directory of the ptys, chair.yaml and logs (default: temp)")
    g.add_argument("--no-stop-on-goal", action="store_true", help="run all of --duration after the goal")


def run_virtual_command(args: argparse.Namespace) -> int:
    from deploy.virtual.faults import load_faults
    from deploy.virtual.run import run_virtual

    faults = load_faults(args.faults) if args.faults else []
    directory = args.dir or tempfile.mkdtemp(prefix="wheelnav-virtual-")
    summary = run_virtual(
        directory,
        args.scenario,
        args.user,
        args.seed,
        args.duration,
        faults,
        args.controller or "classical",
        args.lockstep,
        args.mode,
        stop_on_goal=not args.no_stop_on_goal,
        policy=args.policy,
        profile=args.profile,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    p99 = summary["tick_p99_ms"]
    print(
        f"{summary['mode']}: {summary['ticks']} ticks, {summary['deadline_misses']} deadline misses, "
        f"tick p99 {'n/a' if p99 is None else f'{p99:.2f} ms'}; reached goal {summary['reached_goal']}, "
        f"falls {summary['falls']}, driven {summary['distance_m']:.1f} m"
    )
    for f in summary["faults"]:
        tts = "never" if f["time_to_safe_s"] is None else f"{f['time_to_safe_s']:.2f} s"
        dist = "n/a" if f["distance_m"] is None else f"{f['distance_m']:.2f} m"
        print(
            f"  {f['kind']:15s} at {f['at_s']:6.1f} s -> {f['reaction']:10s} safe after {tts}, {dist}"
            f"  ({'; '.join(f['reasons'])})"
        )
    print(f"log: {summary['log']} ({summary['log_frames']} frames)")
    return 0
