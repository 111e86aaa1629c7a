"""``wheelnav nmea FILE|- [--port DEV --baud N --duration S] [--json] [--csv OUT]``.

Decodes an NMEA log, stdin or a serial port (pyserial; any ``serial_for_url`` URL, e.g. ``loop://``)
and prints epochs, fixes, rejected lines by reason, HDOP/EPE summary and the track length.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import statistics
import sys
import time

from classic.errors import NmeaSourceError, WheelnavError
from classic.gps.geo import distance_m
from classic.gps.nmea import NmeaReader, NmeaStats
from classic.types import GpsFix

FIELDS = [f.name for f in dataclasses.fields(GpsFix)]
CHUNK = 4096


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", nargs="?", help="NMEA log file, or - for stdin (omit with --port)")
    parser.add_argument("--port", help="serial device or pyserial URL (e.g. /dev/ttyUSB0, loop://)")
    parser.add_argument("--baud", type=int, default=4800, help="serial baud rate (default 4800)")
    parser.add_argument("--duration", type=float, default=None, help="with --port: stop after S seconds")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--csv", metavar="OUT", help="write one CSV row per epoch to OUT")


class Summary:
    """Running figures over the emitted epochs (O(1) memory except the HDOP/EPE samples)."""

    def __init__(self) -> None:
        self.first: GpsFix | None = None
        self.last: GpsFix | None = None
        self.track_m = 0.0
        self.hdop: list[float] = []
        self.epe: list[float] = []

    def add(self, fix: GpsFix) -> None:
        if fix.hdop is not None:
            self.hdop.append(fix.hdop)
        if fix.epe_m is not None:
            self.epe.append(fix.epe_m)
        if not fix.has_fix:
            return
        if self.last is not None:
            self.track_m += distance_m(self.last.lat_deg, self.last.lon_deg, fix.lat_deg, fix.lon_deg)
        self.first = self.first or fix
        self.last = fix


def _chunks_from_file(path: str):
    try:
        fh = sys.stdin.buffer if path == "-" else open(path, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise NmeaSourceError(f"cannot open {path}: {exc.strerror or exc}") from exc
    try:
        while True:
            try:
                chunk = fh.read(CHUNK)
            except OSError as exc:
                raise NmeaSourceError(f"cannot read {path}: {exc.strerror or exc}") from exc
            if not chunk:
                return
            yield chunk, time.monotonic()
    finally:
        if fh is not sys.stdin.buffer:
            fh.close()


def _chunks_from_port(url: str, baud: int, duration_s: float | None):
    import serial  # pyserial, imported only for --port

    try:
        port = serial.serial_for_url(url, baudrate=baud, timeout=0.1)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise NmeaSourceError(f"cannot open serial port {url}: {exc}") from exc
    start = time.monotonic()
    try:
        while duration_s is None or time.monotonic() - start < duration_s:
            try:
                chunk = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise NmeaSourceError(f"cannot read serial port {url}: {exc}") from exc
            if chunk:
                yield chunk, time.monotonic()
    except KeyboardInterrupt:
        return  # Ctrl-C ends the capture; the summary is still printed
    finally:
        port.close()


def _summary_dict(stats: NmeaStats, summary: Summary) -> dict:
    return {
        "fixes": stats.fixes,
        "epochs": stats.epochs,
        "rejected": stats.rejected_dict(),
        "first_fix": None if summary.first is None else dataclasses.asdict(summary.first),
        "last_fix": None if summary.last is None else dataclasses.asdict(summary.last),
        "track_length_m": summary.track_m,
    }


def _spread(values: list[float]) -> str:
    if not values:
        return "-"
    return f"min {min(values):.2f}  median {statistics.median(values):.2f}  max {max(values):.2f}"


def _fmt_fix(fix: GpsFix | None) -> str:
    if fix is None:
        return "-"
    return f"{fix.date} utc {fix.utc_s:.3f} s  lat {fix.lat_deg:.7f}  lon {fix.lon_deg:.7f}"


def _print_table(stats: NmeaStats, summary: Summary) -> None:
    rejected = stats.rejected_dict()
    print(f"epochs           {stats.epochs}")
    print(f"fixes            {stats.fixes}  (no fix: {stats.epochs - stats.fixes})")
    print("sentences        " + (", ".join(f"{k} {v}" for k, v in sorted(stats.sentences.items())) or "-"))
    print("ignored          " + (", ".join(f"{k} {v}" for k, v in sorted(stats.ignored.items())) or "-"))
    print(f"rejected         {sum(rejected.values())}: " + ", ".join(f"{k} {v}" for k, v in rejected.items()))
    print(f"comment lines    {stats.comments}")
    print(f"HDOP             {_spread(summary.hdop)}")
    print(f"EPE (m)          {_spread(summary.epe)}")
    print(f"track length     {summary.track_m:.2f} m")
    print(f"first fix        {_fmt_fix(summary.first)}")
    print(f"last fix         {_fmt_fix(summary.last)}")


def run(args: argparse.Namespace) -> int:
    if (args.source is None) == (args.port is None):
        raise NmeaSourceError("give exactly one source: FILE, - (stdin) or --port DEV")
    if args.port is not None:
        chunks = _chunks_from_port(args.port, args.baud, args.duration)
    else:
        chunks = _chunks_from_file(args.source)
    reader, summary = NmeaReader(), Summary()
    out_file = writer = None
    if args.csv:
        try:
            out_file = open(args.csv, "w", newline="")  # noqa: SIM115 (closed below)
        except OSError as exc:
            raise WheelnavError(f"cannot write {args.csv}: {exc.strerror or exc}") from exc
        writer = csv.DictWriter(out_file, fieldnames=FIELDS)
        writer.writeheader()

    def emit(fixes: list[GpsFix]) -> None:
        for fix in fixes:
            summary.add(fix)
            if writer is not None:
                writer.writerow({k: ("" if v is None else v) for k, v in dataclasses.asdict(fix).items()})

    try:
        for chunk, t_s in chunks:
            emit(reader.feed(chunk, t_s))
        emit(reader.flush())
    finally:
        if out_file is not None:
            out_file.close()
    if args.json:
        print(json.dumps(_summary_dict(reader.stats, summary), indent=2))
    else:
        _print_table(reader.stats, summary)
    return 0
