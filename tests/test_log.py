"""deploy.log: MCAP round trip (exact floats, non-finite values), JSON schemas, Foxglove-readable channels,
crash safety (a SIGKILLed writer loses at most flush_s) and tolerant reading of truncated files."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from classic.types import Frame, GpsFix, Joystick, LaserScan, Odometry
from deploy.config import LogConf
from deploy.foxglove import SCHEMAS as FOXGLOVE_SCHEMAS
from deploy.log import SCHEMAS, LogError, LogWriter, frame_to_dict, read_log

ROOT = Path(__file__).resolve().parents[1]


def sample_frame(k: int, rng: np.random.Generator) -> Frame:
    t = 100.0 + 0.1 * k
    gps = GpsFix(
        t_s=t - 0.05,
        utc_s=43200.0 + t,
        date="2011-06-15",
        lat_deg=45.50231 + rng.normal() * 1e-5,
        lon_deg=-73.62751 + rng.normal() * 1e-5,
        quality=2,
        num_sats=9,
        hdop=0.9,
        speed_m_s=float(rng.random()),
        course_deg=float(rng.random() * 360),
        hpe_m=1.8,
    )
    ranges = rng.random(181) * 8.0
    ranges[3] = math.inf  # a no-return some driver might report as inf
    scan = LaserScan(t - 0.03, np.deg2rad(np.arange(181.0)), ranges, 8.0)
    return Frame(
        t,
        Odometry(t, float(rng.normal()), float(rng.normal()), 0.1, k * 17, -k * 13),
        Joystick(t, float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1))),
        gps if k % 3 else None,
        scan if k % 4 else None,
        estop=(k == 7),
        gps_withheld=None if k % 3 else gps,  # the supervisor held this fix back from the controller
    )


def frames_equal(a: Frame, b: Frame) -> bool:
    if (a.t_s, a.odometry, a.joystick, a.gps, a.estop, a.gps_withheld) != (
        b.t_s,
        b.odometry,
        b.joystick,
        b.gps,
        b.estop,
        b.gps_withheld,
    ):
        return False
    if (a.laser is None) != (b.laser is None):
        return False
    if a.laser is None:
        return True
    return (
        a.laser.t_s == b.laser.t_s
        and a.laser.max_range_m == b.laser.max_range_m
        and np.array_equal(a.laser.angles_rad, b.laser.angles_rad)
        and np.array_equal(a.laser.ranges_m, b.laser.ranges_m)
    )


def test_round_trip_is_exact_and_channels_have_json_schemas(tmp_path):
    from mcap.reader import make_reader

    rng = np.random.default_rng(7)
    frames = [sample_frame(k, rng) for k in range(50)]
    w = LogWriter(tmp_path / "a.mcap", LogConf(fsync=False))
    for f in frames:
        w.write("/frame", f.t_s, frame_to_dict(f))
    w.write("/health", 200.0, {"t_s": 200.0, "source": "gps", "event": "fault", "ok": False, "detail": "x"})
    w.close()
    got = read_log(tmp_path / "a.mcap")
    assert got.complete and not got.truncated
    back = list(got.frames())
    assert len(back) == len(frames) and all(frames_equal(a, b) for a, b in zip(frames, back, strict=True))
    assert back[1].laser.ranges_m[3] == math.inf
    # the standard (seeking) reader sees the same: summary, schemas, JSON encoding (what Foxglove needs)
    with open(tmp_path / "a.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        every = {**SCHEMAS, **FOXGLOVE_SCHEMAS}
        assert set(topics) == set(every)
        for c in topics.values():
            schema = summary.schemas[c.schema_id]
            assert c.message_encoding == "json" and schema.encoding == "jsonschema"
            assert json.loads(schema.data) == every[c.topic]
        n = sum(1 for _ in reader.iter_messages(topics=["/frame"]))
    assert n == 50
    assert b"Infinity" not in (tmp_path / "a.mcap").read_bytes()  # strict JSON only


def test_truncated_file_reads_a_prefix_at_every_cut(tmp_path):
    rng = np.random.default_rng(3)
    frames = [sample_frame(k, rng) for k in range(60)]
    w = LogWriter(tmp_path / "full.mcap", LogConf(fsync=False, chunk_size=4096))
    for i, f in enumerate(frames):
        w.write("/frame", f.t_s, frame_to_dict(f))
        if i % 10 == 9:
            w.flush(f.t_s)
    w.close()
    data = (tmp_path / "full.mcap").read_bytes()
    full = read_log(tmp_path / "full.mcap")
    previous = 0
    for cut in np.linspace(8, len(data) - 1, 57).astype(int):
        p = tmp_path / "cut.mcap"
        p.write_bytes(data[:cut])
        got = read_log(p)
        n = len(got.messages)
        assert got.truncated and (not got.complete or n == len(full.messages))  # cut in the end magic
        assert got.messages == full.messages[:n]  # a clean prefix, never garbage
        assert n >= previous
        previous = n
    assert previous >= 50  # cut in the last chunk or the summary: the flushed chunks are all there
    (tmp_path / "junk.mcap").write_bytes(b"not mcap at all")
    with pytest.raises(LogError):
        read_log(tmp_path / "junk.mcap")


WRITER = textwrap.dedent("""
    import sys, time
    from classic.types import Frame, Joystick, Odometry
    from deploy.config import LogConf
    from deploy.log import LogWriter, frame_to_dict
    w = LogWriter(sys.argv[1], LogConf(flush_s=float(sys.argv[2])))
    k = 0
    while True:
        t = time.monotonic()
        f = Frame(t, Odometry(t, 0.5, 0.0, 0.1, k, k), Joystick(t, 0.0, 0.0))
        w.write("/frame", t, frame_to_dict(f))
        w.maybe_flush(t, 0.02)
        print(repr(t), flush=True)
        k += 1
        time.sleep(0.02)
""")


@pytest.mark.realtime
def test_sigkill_loses_at_most_the_flush_interval(tmp_path):
    """A SIGKILLed writer's file is a readable, exact prefix that holds every frame older than 1 s.

    The flush runs on a writer thread every ``flush_s`` = 0.3 s of wall time, so the bound is a
    wall-clock one: the test is marked ``realtime`` (run serially after the parallel suite) and asserts
    at most the last second lost (flush_s is capped at 1 s), not the 0.3 s a quiet machine gives.
    """
    path = tmp_path / "killed.mcap"
    flush_s = 0.3
    promise_s = 1.0  # LogConf caps flush_s at 1 s; the rest is the writer thread late on a loaded machine
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path), str(flush_s)], stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT
    )
    written = []
    try:
        while len(written) < 150:  # ~3 s of frames at 50 Hz
            written.append(float(proc.stdout.readline()))
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=10)
    # at most one more line was written after the last one we read
    got = read_log(path)
    assert not got.complete
    times = [m.data["t_s"] for m in got.topic("/frame")]
    assert times == written[: len(times)]  # a prefix, in order, exact
    last_printed = written[-1]
    must_have = [t for t in written if t <= last_printed - promise_s]
    assert len(must_have) > 10 and times[: len(must_have)] == must_have
    print(
        f"\nSIGKILL after {len(written)} frames: {len(times)} readable, "
        f"last {last_printed - times[-1]:.3f} s before the last written (flush every {flush_s} s)"
    )


def test_sick_scan_is_compact_mm_integers_and_exact():
    from deploy.drivers.sick import SickConf
    from deploy.log import encode, frame_from_dict

    rng = np.random.default_rng(1)
    raw = rng.integers(1, 8183, 181)
    ranges = np.where(raw > 8000, 8.0, raw * 0.001)  # as the driver decodes mm values (no return -> max)
    scan = LaserScan(3.0, SickConf().angles_rad(), ranges, 8.0)
    f = Frame(3.0, Odometry(3.0, 0.1, 0.0, 0.1), Joystick(3.0, 0.0, 0.0), None, scan)
    d = json.loads(encode(frame_to_dict(f)))
    laser = d["laser"]
    assert "ranges_f64" not in laser and laser["ranges_mm"] == np.rint(ranges * 1000).astype(int).tolist()
    assert laser["angle_min_rad"] == scan.angles_rad[0]
    assert laser["angle_increment_rad"] == pytest.approx(np.deg2rad(1.0))
    assert frames_equal(frame_from_dict(d), f)
    assert len(encode(frame_to_dict(f))) < 0.6 * len(json.dumps(ranges.tolist() + scan.angles_rad.tolist()))
    v1 = {
        **d,
        "laser": {"t_s": 3.0, "max_range_m": 8.0, "angles_rad": scan.angles_rad.tolist(), "ranges_m": ranges.tolist()},
    }
    assert frames_equal(frame_from_dict(v1), f)  # log version 1 still reads


def test_threaded_writer_writes_the_inline_file_byte_for_byte(tmp_path):
    rng = np.random.default_rng(9)
    frames = [sample_frame(k, rng) for k in range(40)]
    for name, threaded in (("t.mcap", True), ("i.mcap", False)):
        w = LogWriter(tmp_path / name, LogConf(fsync=False, chunk_size=4096), threaded=threaded)
        for i, f in enumerate(frames):
            w.write("/frame", f.t_s, frame_to_dict(f))
            if i % 7 == 6:
                w.flush(f.t_s, wait=i == 20)
        w.close()
        assert w.dropped == 0 and w.error is None
    assert (tmp_path / "t.mcap").read_bytes() == (tmp_path / "i.mcap").read_bytes()
