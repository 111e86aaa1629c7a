"""Session logs in MCAP: every Frame, every tick's commands and decision, every health event.

Format (Foxglove opens it): MCAP (``mcap`` package), one channel per topic, ``message_encoding =
"json"``, a JSON Schema (``jsonschema`` encoding) per channel; ``log_time`` = the loop clock in ns.

- ``/session`` (once, first): ``config`` (the ChairConfig as a mapping), ``controller``, ``policy``,
  ``route`` (name, lat/lon points, datum), ``start`` pose (ENU m, rad), ``t0_s``.
- ``/frame`` (every tick): the :class:`~classic.types.Frame` the controller stepped on (with
  ``gps_withheld`` when the supervisor held the fix back). Its scan is
  compact: ``ranges_mm`` (JSON integers, what Foxglove plots; a non-finite range is ``null``) and, only
  when ``ranges_mm * 0.001`` is not the float64 range bit for bit (never for a SICK in mm mode, whose
  driver computes exactly that), ``ranges_f64`` (base64 of the little-endian float64 array); the beam
  angles as ``angle_min_rad``/``angle_increment_rad`` (readable) plus ``angles_f64`` (base64 float64,
  exact; encoded once per distinct angle array). Log version 1 (plain float arrays) still reads.
- ``/tick`` (every tick): ``raw`` (the controller's command), ``decision`` (the safety supervisor's),
  ``sent`` (after the limiter), ``wheels`` (RoboteQ commands), timing (``late_s``, ``overruns``).
- ``/health`` (on change): ``source`` (``gps``, ``laser``, ``drive``, ``safety``, ``loop``,
  ``controller``), ``event``, ``ok``, ``detail``.
- Foxglove's standard schemas for its Map and 3D panels (``/gps/fix``, ``/laser/scan``, ``/tf``,
  ``/pose/estimate``, ``/pose/true``): :mod:`deploy.foxglove`.

Floats are written exactly (``repr`` round trip); NaN/±inf, not valid JSON, as the strings ``"nan"``,
``"inf"``, ``"-inf"``, which ``float()`` reads back. Crash safety: the writer closes its chunk and
writes it out (then ``fsync``) at least every ``LogConf.flush_s`` (≤ 1 s), so a SIGKILL or a power
cut loses at most that. The caller (the 10 Hz tick) only encodes the JSON; building the MCAP records,
compressing, writing and fsync run on a writer thread fed by a bounded queue (a stalled disk never
stalls the loop: a message that finds the queue full is dropped and counted in ``dropped``).
:func:`read_log` reads sequentially, CRCs checked, and stops cleanly at a
truncated or torn tail (``LogContents.truncated``), so such a file is still readable up to its last
complete chunk.

Over 500 lines on purpose: the one MCAP log format (schemas, codec, writer, reader) kept in one file so the
format changes in one place and the writer and reader cannot drift apart.
"""

from __future__ import annotations

import base64
import json
import logging
import math
import os
import queue
import struct
import threading
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from classic.errors import WheelnavError
from classic.types import Command, Frame, GpsFix, Joystick, LaserScan, Odometry

log = logging.getLogger(__name__)

LOG_VERSION = 2

_NUM = {"type": ["number", "string"]}
_OPT_NUM = {"type": ["number", "string", "null"]}
_CMD = {"type": "object", "properties": {"v_m_s": _NUM, "omega_rad_s": _NUM, "source": {"type": "string"}}}
_GPS_FIELDS = (
    "t_s",
    "utc_s",
    "date",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "geoid_sep_m",
    "quality",
    "fix_mode",
    "num_sats",
    "hdop",
    "pdop",
    "vdop",
    "speed_m_s",
    "course_deg",
    "hpe_m",
    "vpe_m",
    "epe_m",
)
_GPS_SCHEMA = {
    "type": ["object", "null"],
    "properties": {**{k: _OPT_NUM for k in _GPS_FIELDS}, "date": {"type": ["string", "null"]}},
}
SCHEMAS: dict[str, dict] = {
    "/session": {
        "type": "object",
        "title": "wheelnav.Session",
        "properties": {
            "version": {"type": "integer"},
            "config": {"type": "object"},
            "controller": {"type": "string"},
            "policy": {"type": ["string", "null"]},
            "policy_sha256": {"type": ["string", "null"]},
            "route": {"type": "object"},
            "start": {"type": ["object", "null"]},
            "t0_s": _NUM,
        },
    },
    "/frame": {
        "type": "object",
        "title": "wheelnav.Frame",
        "properties": {
            "t_s": _NUM,
            "odometry": {
                "type": "object",
                "properties": {
                    "t_s": _NUM,
                    "v_m_s": _NUM,
                    "omega_rad_s": _NUM,
                    "dt_s": _NUM,
                    "left_ticks": {"type": "integer"},
                    "right_ticks": {"type": "integer"},
                },
            },
            "joystick": {"type": "object", "properties": {"t_s": _NUM, "forward": _NUM, "turn": _NUM}},
            "gps": _GPS_SCHEMA,
            "gps_withheld": {**_GPS_SCHEMA, "description": "a fix the safety supervisor withheld (never fused)"},
            "laser": {
                "type": ["object", "null"],
                "properties": {
                    "t_s": _NUM,
                    "max_range_m": _NUM,
                    "angle_min_rad": _NUM,
                    "angle_increment_rad": _NUM,
                    "ranges_mm": {
                        "type": "array",
                        "items": {"type": ["integer", "null"]},
                        "description": "ranges in mm, rounded (null: not finite)",
                    },
                    "ranges_f64": {
                        "type": "string",
                        "contentEncoding": "base64",
                        "description": "exact ranges (m), little-endian float64, when ranges_mm*0.001 is not exact",
                    },
                    "angles_f64": {
                        "type": "string",
                        "contentEncoding": "base64",
                        "description": "exact beam angles (rad), little-endian float64",
                    },
                },
            },
            "estop": {"type": "boolean"},
        },
    },
    "/tick": {
        "type": "object",
        "title": "wheelnav.Tick",
        "properties": {
            "t_s": _NUM,
            "index": {"type": "integer"},
            "late_s": _NUM,
            "overruns": {"type": "integer"},
            "prev_tick_s": _OPT_NUM,
            "raw": _CMD,
            "sent": _CMD,
            "wheels": {"type": "array", "items": {"type": "integer"}},
            "decision": {
                "type": "object",
                "properties": {
                    "state": {"type": "string"},
                    "stop": {"type": "boolean"},
                    "brake": {"type": "boolean"},
                    "speed_cap_m_s": _OPT_NUM,
                    "gps_usable": {"type": "boolean"},
                    "reset_motion": {"type": "boolean"},
                    "reasons": {"type": "array", "items": {"type": "string"}},
                },
            },
        },
    },
    "/health": {
        "type": "object",
        "title": "wheelnav.HealthEvent",
        "properties": {
            "t_s": _NUM,
            "source": {"type": "string"},
            "event": {"type": "string"},
            "ok": {"type": "boolean"},
            "detail": {"type": "string"},
        },
    },
}
TOPICS = tuple(SCHEMAS)


class LogError(WheelnavError):
    """A log file cannot be opened or is not a wheelnav MCAP log."""


# ---- JSON encoding --------------------------------------------------------------------------------
def _clean(value: Any) -> Any:
    """JSON-safe copy: numpy to lists, non-finite floats to strings ``float()`` reads back."""
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else repr(f)
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, np.integer):
        return int(value)
    return value


_DUMPS = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def encode(payload: dict) -> bytes:
    """Strict JSON bytes; the plain payload goes straight to the C encoder, the slow cleaning walk only
    when it holds numpy values or non-finite floats."""
    try:
        return _DUMPS(payload).encode("utf-8")
    except (TypeError, ValueError):
        return _DUMPS(_clean(payload)).encode("utf-8")


def _b64_f64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f8").tobytes()).decode("ascii")


def _f64_b64(s: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(s), dtype="<f8").astype(float)


_ANGLES: list = [b"", {}]
"""The last angle array seen (its bytes) and its encoding: a driver's are the same every scan."""


def _angles(a: np.ndarray) -> dict:
    key = a.tobytes()
    if key != _ANGLES[0]:
        inc = float(a[1] - a[0]) if a.size > 1 else 0.0
        _ANGLES[1] = {
            "angle_min_rad": float(a[0]) if a.size else 0.0,
            "angle_increment_rad": inc,
            "angles_f64": _b64_f64(a),
        }
        _ANGLES[0] = key
    return _ANGLES[1]


def scan_to_dict(s: LaserScan) -> dict:
    """A scan, compact and exact (module doc)."""
    r = np.asarray(s.ranges_m, dtype=float)
    out = {"t_s": s.t_s, "max_range_m": s.max_range_m, **_angles(np.asarray(s.angles_rad, dtype=float))}
    if np.isfinite(r).all():
        mm = np.rint(r * 1000.0)
        out["ranges_mm"] = mm.astype(np.int64).tolist()
        if not np.array_equal(mm * 0.001, r):
            out["ranges_f64"] = _b64_f64(r)
    else:
        fin = np.isfinite(r)
        mm = np.rint(np.where(fin, r, 0.0) * 1000.0).astype(np.int64).tolist()
        out["ranges_mm"] = [v if ok else None for v, ok in zip(mm, fin.tolist(), strict=True)]
        out["ranges_f64"] = _b64_f64(r)
    return out


def scan_from_dict(s: dict) -> LaserScan:
    if "ranges_m" in s:  # log version 1
        return LaserScan(
            float(s["t_s"]),
            np.array([float(v) for v in s["angles_rad"]]),
            np.array([float(v) for v in s["ranges_m"]]),
            float(s["max_range_m"]),
        )
    if "ranges_f64" in s:
        ranges = _f64_b64(s["ranges_f64"])
    else:
        ranges = np.array(s["ranges_mm"], dtype=np.int64) * 0.001
    return LaserScan(float(s["t_s"]), _f64_b64(s["angles_f64"]), ranges, float(s["max_range_m"]))


def command_to_dict(c: Command) -> dict:
    return {"v_m_s": c.v_m_s, "omega_rad_s": c.omega_rad_s, "source": c.source}


def command_from_dict(d: dict) -> Command:
    return Command(float(d["v_m_s"]), float(d["omega_rad_s"]), d.get("source", ""))


def frame_to_dict(f: Frame, laser: bool = True) -> dict:
    o, j = f.odometry, f.joystick
    out = {
        "t_s": f.t_s,
        "odometry": {
            "t_s": o.t_s,
            "v_m_s": o.v_m_s,
            "omega_rad_s": o.omega_rad_s,
            "dt_s": o.dt_s,
            "left_ticks": int(o.left_ticks),
            "right_ticks": int(o.right_ticks),
        },
        "joystick": {"t_s": j.t_s, "forward": j.forward, "turn": j.turn},
        "gps": _gps_to_dict(f.gps),
        "laser": None,
        "estop": bool(f.estop),
    }
    if f.gps_withheld is not None:
        out["gps_withheld"] = _gps_to_dict(f.gps_withheld)
    if f.laser is not None and laser:
        out["laser"] = scan_to_dict(f.laser)
    return out


def frame_from_dict(d: dict) -> Frame:
    o, j = d["odometry"], d["joystick"]
    odo = Odometry(
        float(o["t_s"]),
        float(o["v_m_s"]),
        float(o["omega_rad_s"]),
        float(o["dt_s"]),
        int(o["left_ticks"]),
        int(o["right_ticks"]),
    )
    joy = Joystick(float(j["t_s"]), float(j["forward"]), float(j["turn"]))
    laser = None if d.get("laser") is None else scan_from_dict(d["laser"])
    return Frame(
        float(d["t_s"]),
        odo,
        joy,
        _gps_from_dict(d.get("gps")),
        laser,
        bool(d.get("estop", False)),
        _gps_from_dict(d.get("gps_withheld")),
    )


def _gps_to_dict(fix: GpsFix | None) -> dict | None:
    return None if fix is None else {k: getattr(fix, k) for k in _GPS_FIELDS}


def _gps_from_dict(g: dict | None) -> GpsFix | None:
    if g is None:
        return None
    kw = {}
    for k in _GPS_FIELDS:
        v = g.get(k)
        if v is not None and k != "date":
            v = int(v) if k in ("quality", "fix_mode", "num_sats") else float(v)
        kw[k] = v
    kw["quality"] = kw["quality"] or 0
    return GpsFix(**kw)


# ---- writing ----------------------------------------------------------------------------------------
class LogWriter:
    """An MCAP session log; ``write(topic, t_s, payload)``, ``maybe_flush(t_s)`` each tick, ``close()``.

    ``write`` encodes the JSON on the caller's thread (the payload is snapshotted there) and queues it;
    a writer thread adds the records, closes the chunk, writes and fsyncs on each queued flush
    (module doc). ``threaded=False`` does it all inline (the same file, byte for byte)."""

    QUEUE_MAX = 4096
    POLL_S = 0.05
    """The writer thread takes the queued messages this often (s)."""
    """Messages the queue holds (~70 s at 10 Hz, about six messages a tick) before dropping."""

    def __init__(self, path: str | Path, conf=None, threaded: bool = True):
        from mcap.writer import CompressionType, Writer

        from deploy.config import LogConf

        self.conf = conf or LogConf()
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise LogError(f"{self.path}: cannot write the log ({exc.strerror})") from exc
        compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
            self.conf.compression
        ]
        if not hasattr(Writer, "flush"):
            raise LogError(
                "the installed mcap package has no Writer.flush (needed for crash safety): pip install -U mcap"
            )
        self._w = Writer(self._fh, chunk_size=self.conf.chunk_size, compression=compression)
        self._w.start(profile="", library="wheelnav")
        self._channels: dict[str, int] = {}
        from deploy.foxglove import SCHEMAS as FOXGLOVE_SCHEMAS

        for topic, schema in {**SCHEMAS, **FOXGLOVE_SCHEMAS}.items():
            sid = self._w.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._w.register_channel(topic, "json", sid)
        self._seq = 0
        self._last_flush_s: float | None = None
        self.messages = 0
        self.dropped = 0
        """Messages lost because the writer thread fell ``QUEUE_MAX`` behind (a stalled disk)."""
        self.flushes = 0
        self.error: BaseException | None = None
        """The writer thread's I/O error, if any (re-raised by :meth:`close`)."""
        self.closed = False
        self._queue: queue.Queue | None = None
        """Flush and close requests for the writer thread (they wake it)."""
        self._pending: deque = deque()
        """Messages for the writer thread: appended without a lock or a wake-up (the writer polls
        every ``POLL_S``), so a tick never hands the interpreter to the writer by notifying it."""
        self._thread: threading.Thread | None = None
        if threaded:
            self._queue = queue.Queue(self.QUEUE_MAX)
            self._thread = threading.Thread(target=self._drain, name="wheelnav-log", daemon=True)
            self._thread.start()

    # -- the caller's side (the tick) ------------------------------------------------------------------
    def write(self, topic: str, t_s: float, payload: dict) -> None:
        ns = max(0, round(t_s * 1e9))
        item = (self._channels[topic], ns, encode(payload), self._seq)
        self._seq += 1
        if self._last_flush_s is None:
            self._last_flush_s = t_s
        if self._queue is None:
            self._add(item)
        else:
            self._put(item)
        self.messages += 1

    def maybe_flush(self, t_s: float, period_s: float = 0.0) -> bool:
        """Flush if the next tick (``period_s`` ahead) would be ``flush_s`` or more past the last flush."""
        if self._last_flush_s is not None and t_s + period_s - self._last_flush_s >= self.conf.flush_s:
            self.flush(t_s)
            return True
        return False

    def flush(self, t_s: float | None = None, wait: bool = False) -> None:
        """Close the current chunk and write it (and fsync when configured); queued behind the messages
        already written (``wait``: return once it is on disk)."""
        self._last_flush_s = t_s
        if self._queue is None:
            self._flush()
            return
        done = threading.Event() if wait else None
        self._queue.put(("flush", done))  # never dropped (the queue may exceed QUEUE_MAX by these)
        if done is not None:
            done.wait()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
        if self.error is None:
            try:
                self._w.finish()
                self._fh.flush()
                if self.conf.fsync:
                    os.fsync(self._fh.fileno())
            except OSError as exc:
                self.error = exc
        self._fh.close()
        if self.dropped:
            log.warning("%s: %d log messages dropped (the writer fell behind)", self.path, self.dropped)
        if self.error is not None:
            raise LogError(f"{self.path}: writing the log failed ({self.error})") from self.error

    def _put(self, item) -> None:
        if self.error is not None:
            self.dropped += 1
            return
        if len(self._pending) >= self.QUEUE_MAX:
            if not self.dropped:
                log.warning("%s: log writer %d messages behind: dropping", self.path, self.QUEUE_MAX)
            self.dropped += 1
            return
        self._pending.append(item)

    # -- the writer thread -----------------------------------------------------------------------------
    def _add(self, item) -> None:
        channel, ns, data, seq = item
        self._w.add_message(channel, log_time=ns, data=data, publish_time=ns, sequence=seq)

    def _flush(self) -> None:
        self._w.flush()
        if self.conf.fsync:
            os.fsync(self._fh.fileno())
        self.flushes += 1

    def _drain(self) -> None:
        q, pending = self._queue, self._pending
        while True:
            try:
                request = q.get(timeout=self.POLL_S)
            except queue.Empty:
                request = "poll"
            while pending:  # the messages queued before the request first
                self._handle(pending.popleft())
            if request is None:
                return
            if request != "poll":
                self._handle(request)

    def _handle(self, item) -> None:
        if self.error is not None:
            if item[0] == "flush" and item[1] is not None:
                item[1].set()
            return
        try:
            if item[0] == "flush":
                self._flush()
                if item[1] is not None:
                    item[1].set()
            else:
                self._add(item)
        except Exception as exc:  # disk full, I/O error: keep the loop alive, report at close
            log.error("%s: log writer failed: %s", self.path, exc)
            self.error = exc
            if item[0] == "flush" and item[1] is not None:
                item[1].set()


# ---- reading ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LogMessage:
    topic: str
    t_s: float
    """log_time in seconds."""
    data: dict


@dataclass
class LogContents:
    messages: list[LogMessage] = field(default_factory=list)
    complete: bool = False
    """The footer was read: the writer closed the file."""
    truncated: bool = False
    """The file ends inside a record (crash, power cut) or a chunk failed its CRC: read up to there."""
    error: str = ""

    def topic(self, name: str) -> list[LogMessage]:
        return [m for m in self.messages if m.topic == name]

    @property
    def session(self) -> dict | None:
        s = self.topic("/session")
        return s[0].data if s else None

    def frames(self) -> Iterator[Frame]:
        for m in self.topic("/frame"):
            yield frame_from_dict(m.data)


def read_log(path: str | Path) -> LogContents:
    """Read every message that is intact, in file order (tolerates a truncated tail; see module doc)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message
    from mcap.stream_reader import StreamReader

    path = Path(path)
    try:
        fh = open(path, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from exc
    out = LogContents()
    channels: dict[int, str] = {}
    with fh:
        head = fh.read(8)
        if head != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not an MCAP file")
        fh.seek(0)
        records = StreamReader(fh, validate_crcs=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except (McapError, struct.error, ValueError, EOFError) as exc:
                # mcap raises EndOfFile at a cut; CRC, zstd and struct errors inside a torn chunk
                out.truncated = True
                out.error = f"{type(exc).__name__}: {exc}"
                break
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels.get(record.channel_id)
                if topic is None:
                    continue
                try:
                    data = json.loads(record.data)
                except ValueError as exc:
                    out.truncated, out.error = True, f"bad JSON in {topic}: {exc}"
                    break
                out.messages.append(LogMessage(topic, record.log_time / 1e9, data))
            elif isinstance(record, Footer):
                out.complete = True
    if out.truncated:
        log.warning("%s: log ends early (%s); %d messages read", path, out.error, len(out.messages))
    return out
