"""``wheelnav route FILE.gpx``: points, segments (length, bearing, turn) and total length of a GPX route.

Optionally transposed onto a sidewalk (``--side``/``--offset``, §2.17) and densified to a waypoint
spacing (``--spacing``). ``--json`` prints ``{"total_length_m", "points", "segments"}``.
"""

from __future__ import annotations

import argparse
import json

from classic.errors import RouteError
from classic.navigation.gpx import KINDS, load_gpx
from classic.navigation.route import Route


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="GPX 1.0/1.1 file")
    parser.add_argument(
        "--kind",
        choices=KINDS,
        default="auto",
        help="route (rte + Garmin shaping points), track or waypoints; auto = route, else track, else waypoints",
    )
    parser.add_argument(
        "--index", type=int, default=None, help="which route/track of the file (0-based; default: the first non-empty)"
    )
    parser.add_argument(
        "--side",
        choices=("right", "left"),
        default=None,
        help="transpose onto this sidewalk (needs --offset; default right)",
    )
    parser.add_argument(
        "--offset",
        type=float,
        default=None,
        metavar="M",
        help="lateral offset of the sidewalk path from the GPX centreline, metres",
    )
    parser.add_argument(
        "--spacing",
        type=float,
        default=None,
        metavar="M",
        help="densify to points at most M metres apart (keeps the vertices)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def build_route(args: argparse.Namespace) -> Route:
    """The route the arguments describe: loaded, then offset, then densified."""
    route = load_gpx(args.file, kind=args.kind, index=args.index)
    if args.offset is not None:
        route = route.offset(args.side or "right", args.offset)
    elif args.side is not None:
        raise RouteError("--side needs --offset M (the lateral distance in metres)")
    if args.spacing is not None:
        route = route.densified(args.spacing)
    return route


def as_dict(route: Route) -> dict:
    """JSON-ready summary; a segment's turn is the turn at its start vertex (null: start of an open route)."""
    xy = route.xy_m
    points = [
        {"lat": float(a), "lon": float(b), "x_m": float(x), "y_m": float(y)}
        for a, b, (x, y) in zip(route.lat_deg, route.lon_deg, xy, strict=True)
    ]
    turns = [route.closing_turn_deg, *(float(t) for t in route.turns_deg)]
    segments = [
        {"length_m": s.length_m, "bearing_deg": s.bearing_deg, "turn_deg": t}
        for s, t in zip(route.segments, turns, strict=True)
    ]
    return {"total_length_m": route.total_length_m, "points": points, "segments": segments}


def run(args: argparse.Namespace) -> int:
    route = build_route(args)
    summary = as_dict(route)
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    frame = route.frame
    print(
        f"route {route.name!r}: {len(route)} points, {'closed' if route.closed else 'open'}, "
        f"ENU frame about lat {frame.lat0_deg:.7f} lon {frame.lon0_deg:.7f}"
    )
    if route.dropped_duplicates:
        print(f"dropped {route.dropped_duplicates} consecutive duplicate point(s)")
    print(f"{'#':>4} {'lat_deg':>12} {'lon_deg':>13} {'x_m':>10} {'y_m':>10}")
    for k, p in enumerate(summary["points"]):
        print(f"{k:>4} {p['lat']:>12.7f} {p['lon']:>13.7f} {p['x_m']:>10.2f} {p['y_m']:>10.2f}")
    print(f"{'seg':>4} {'from-to':>9} {'length_m':>10} {'bearing_deg':>12} {'turn_deg':>9}")
    for k, s in enumerate(summary["segments"]):
        turn = "-" if s["turn_deg"] is None else f"{s['turn_deg']:+.1f}"
        print(f"{k:>4} {f'{k}-{k + 1}':>9} {s['length_m']:>10.2f} {s['bearing_deg']:>12.1f} {turn:>9}")
    print(f"total length {route.total_length_m:.2f} m (turn: + = right, at the segment's start)")
    return 0
