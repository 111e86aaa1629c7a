"""``wheelnav bench nmea``: NMEA decoding throughput (sentences/s) on the gpsd logs, clean and with
seeded garbage mixed in, against pynmeagps' own ``NMEAReader.parse`` on the same sentences."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from classic.gps.nmea import NmeaReader

LOGS = ("garmin15x", "garmin17n", "garmin48", "haicom-305N", "ublox-lea-5h", "ublox-neo-m9n-nmea")
TARGET = 20_000.0


def _default_data() -> Path:
    env = os.environ.get("WHEELNAV_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=_default_data(), help="shared data dir (has nmea/)")
    parser.add_argument("--repeat", type=int, default=10, help="passes over the logs (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the garbage")
    parser.add_argument("--garbage", type=float, default=0.3, help="garbage lines per real line (0.3)")


def _corpus(data: Path) -> bytes:
    return b"".join((data / "nmea" / f"{name}.log").read_bytes() for name in LOGS)


def _with_garbage(corpus: bytes, ratio: float, seed: int) -> bytes:
    """Insert random byte strings (0-120 bytes, some glued to the next sentence) between lines."""
    rng = np.random.default_rng(seed)
    out = []
    for line in corpus.splitlines(keepends=True):
        if rng.random() < ratio:
            junk = rng.integers(0, 256, size=int(rng.integers(0, 120)), dtype=np.uint8).tobytes()
            out.append(junk if rng.random() < 0.5 else junk + b"\r\n")
        out.append(line)
    return b"".join(out)


def _time_reader(data: bytes, repeat: int, chunk: int = 4096) -> tuple[float, NmeaReader]:
    best = float("inf")
    reader = NmeaReader()
    for _ in range(repeat):
        reader = NmeaReader()
        t0 = time.perf_counter()
        for i in range(0, len(data), chunk):
            reader.feed(data[i : i + chunk], 0.0)
        reader.flush()
        best = min(best, time.perf_counter() - t0)
    return best, reader


def _time_pynmeagps(lines: list[bytes], repeat: int) -> float:
    from pynmeagps import NMEAReader

    best = float("inf")
    for _ in range(max(1, repeat // 3)):
        t0 = time.perf_counter()
        for line in lines:
            try:
                NMEAReader.parse(line)
            except Exception:  # the baseline only counts time
                continue
        best = min(best, time.perf_counter() - t0)
    return best


def measure(args: argparse.Namespace) -> dict:
    corpus = _corpus(args.data)
    lines = [ln.strip() + b"\r\n" for ln in corpus.splitlines() if ln.startswith(b"$")]
    n = len(lines)
    clean_s, reader = _time_reader(corpus, args.repeat)
    dirty = _with_garbage(corpus, args.garbage, args.seed)
    dirty_s, dirty_reader = _time_reader(dirty, args.repeat)
    base_s = _time_pynmeagps(lines, args.repeat)
    st = reader.stats
    return {
        "logs": list(LOGS),
        "sentences": n,
        "epochs": st.epochs,
        "clean_sentences_per_s": round(n / clean_s),
        "garbage_sentences_per_s": round(n / dirty_s),
        "garbage_bytes_ratio": round(len(dirty) / len(corpus), 3),
        "garbage_rejected": dirty_reader.stats.rejected_dict(),
        "garbage_sentences_lost": sum(st.sentences.values()) - sum(dirty_reader.stats.sentences.values()),
        "pynmeagps_parse_sentences_per_s": round(n / base_s),
        "target_sentences_per_s": TARGET,
        "seed": args.seed,
        "repeat": args.repeat,
    }


def format_table(result: dict) -> str:
    slowest = min(result["clean_sentences_per_s"], result["garbage_sentences_per_s"])
    ok = "meets" if slowest >= TARGET else "MISSES"
    rows = [
        f"NMEA decoding on {len(result['logs'])} gpsd logs: {result['sentences']} sentences, "
        f"{result['epochs']} epochs (best of {result['repeat']})",
        f"  classic.gps.nmea, clean            {result['clean_sentences_per_s']:>9,d} sentences/s",
        f"  classic.gps.nmea, with garbage     {result['garbage_sentences_per_s']:>9,d} sentences/s  "
        f"(x{result['garbage_bytes_ratio']} bytes, seed {result['seed']}, "
        f"lost {result['garbage_sentences_lost']})",
        f"  pynmeagps NMEAReader.parse     {result['pynmeagps_parse_sentences_per_s']:>9,d} sentences/s",
        f"  target                         {int(result['target_sentences_per_s']):>9,d} sentences/s: {ok}",
        "  garbage rejected: " + ", ".join(f"{k} {v}" for k, v in result["garbage_rejected"].items()),
    ]
    return "\n".join(rows)
