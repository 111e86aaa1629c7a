"""NMEA 0183 stream reader (§2.8): bytes in, one :class:`GpsFix` per epoch out.

Decodes GGA, RMC, VTG, GSA, GLL, ZDA (any talker: GP, GN, GL, ...) and Garmin PGRME. Sentences of one
epoch (same UTC time) merge into one fix; an epoch is emitted when a sentence with another UTC time
arrives, or on :meth:`NmeaReader.flush`. Timeless sentences (GSA, VTG, PGRME) join the current epoch.
Each GLL carries its own time, so garmin48's GLL (1 s after its RMC/GGA) is an epoch of its own:
gpsd does the same (its ``garmin48.log.chk`` reports a TPV at the GLL's time, with the GLL position).

"No fix" is explicit: RMC status V, GGA quality 0, GLL status V or an FAA mode ``N`` in any sentence
of the epoch gives ``lat_deg = lon_deg = None`` and ``quality = 0`` (and no speed, course, altitude).
``quality`` is GGA's; an epoch without GGA but with a valid RMC/GLL gets 1 (2 for FAA mode ``D``).
DOPs of 0.0 (sent by SiRF chips without a fix) are reported as ``None``.

Why pynmeagps, and what this module does around it (measured with pynmeagps 1.1.8):

- Empty fields decode to ``""``, never 0.0 (pynmeagps is right where pynmea2 is not); mapped to None.
- ``validate=VALCKSUM`` raises on a bad checksum and compares a one-digit checksum (``*7``) as a
  string, so rejects it; a line without ``*HH`` returns None. Proprietary sentences (PGRME, PGRMZ ...)
  decode fine; unknown ones decode as "NOMINAL" messages.
- Wrong silently: an unparsable lat/lon/time (``45z7.458``) becomes ``""`` (i.e. "no fix") instead of
  an error; a truncated sentence yields a message that lacks the trailing attributes; a hemisphere
  other than N/S/E/W is taken as positive; lower-case sentences decode. We check the raw fields and
  count those as ``parse`` rejections. Integer fields with garbage raise NMEATypeError (caught).
- Speed: ``NMEAReader.parse`` runs ~20 k sentences/s here, short of the 20 k/s target on a shared
  machine (GSV and RMC cost ~55-65 us each). So framing, checksum and the sentence-type filter are
  done here on bytes, and only the sentence types we use go to ``NMEAMessage`` (its payload entry
  point, no re-split or re-checksum). ``wheelnav bench nmea`` measures the result.

Rejected input is counted per reason in :attr:`NmeaReader.stats` and skipped; the reader never raises
on input. The line buffer is capped (``max_line``), so memory is O(1) in the stream length.
"""

from __future__ import annotations

import datetime
import logging
import math
import re
from collections import Counter
from dataclasses import dataclass, field
from functools import reduce
from operator import xor
from pathlib import Path

from pynmeagps import GET, NMEA_MSGIDS, NMEA_MSGIDS_PROP, NMEAMessage

from classic.errors import NmeaSourceError
from classic.types import GpsFix

log = logging.getLogger(__name__)

KNOT_M_S = 1852.0 / 3600.0
MAX_LINE = 256
"""Longest accepted line in bytes (NMEA 0183 allows 82; proprietary sentences run longer)."""

REJECT_REASONS = ("checksum", "no_checksum", "parse", "unknown", "too_long", "garbage")
"""Why a line or sentence was dropped: bad checksum (one-digit included), no ``*HH``, fields that do
not decode (or a truncated sentence), a sentence type pynmeagps does not know, a line over
``max_line`` bytes, bytes that are not a sentence (stray bytes before ``$`` included)."""

# Sentences we decode: msgID -> (minimum payload length, ((attribute, payload index), ...)).
# The attribute list is what we read; a non-empty raw field that decodes to "" is a parse error.
_USED: dict[str, tuple[int, tuple[tuple[str, int], ...]]] = {
    "GGA": (12, (("time", 0), ("lat", 1), ("lon", 3), ("HDOP", 7), ("alt", 8), ("sep", 10))),
    "RMC": (9, (("time", 0), ("lat", 2), ("lon", 4), ("spd", 6), ("cog", 7), ("date", 8))),
    "VTG": (8, (("cogt", 0), ("sogn", 4), ("sogk", 6))),
    "GSA": (17, (("PDOP", 14), ("HDOP", 15), ("VDOP", 16))),
    "GLL": (6, (("lat", 0), ("lon", 2), ("time", 4))),
    "ZDA": (4, (("time", 0),)),
    "GRME": (5, (("HPE", 0), ("VPE", 2), ("EPE", 4))),
}
_HEMI = {"GGA": (2, 4), "RMC": (3, 5), "GLL": (1, 3)}  # payload indices of N/S and E/W
_KNOWN = frozenset(NMEA_MSGIDS) | frozenset(NMEA_MSGIDS_PROP)
_EOL = re.compile(rb"[\r\n]")
_ADDR = re.compile(r"(?:[A-Z]{2}[A-Z]{3}|P[A-Z0-9]{3,6})")


class _FieldError(ValueError):
    """A sentence's fields do not decode (internal: counted as ``parse``)."""


@dataclass
class NmeaStats:
    """What the reader accepted and rejected so far."""

    sentences: Counter = field(default_factory=Counter)
    """Decoded sentences by type (``GGA``, ``RMC``, ``GRME`` ...)."""
    ignored: Counter = field(default_factory=Counter)
    """Valid sentences of types we do not use (GSV, TXT, PGRMZ ...)."""
    rejected: Counter = field(default_factory=Counter)
    """Rejected lines/sentences by reason (see ``REJECT_REASONS``)."""
    comments: int = 0
    epochs: int = 0
    fixes: int = 0

    def rejected_dict(self) -> dict[str, int]:
        """Every reason in ``REJECT_REASONS`` with its count (zeros included)."""
        return {reason: int(self.rejected.get(reason, 0)) for reason in REJECT_REASONS}


def checksum(body: bytes | str) -> int:
    """NMEA checksum: XOR of the bytes between ``$`` and ``*``."""
    data = body.encode("ascii") if isinstance(body, str) else body
    return reduce(xor, data, 0)


def nmea_sentence(body: str) -> str:
    """``"$BODY*HH\\r\\n"`` with a valid checksum; ``body`` excludes ``$`` and ``*``."""
    return f"${body}*{checksum(body):02X}\r\n"


def _format_dmm(value_deg: float, deg_digits: int, decimals: int) -> str:
    scale = 10**decimals
    total = round(abs(value_deg) * 60.0 * scale)  # integer units of 10^-decimals minutes
    deg, minutes = divmod(total, 60 * scale)
    return f"{deg:0{deg_digits}d}{minutes // scale:02d}.{minutes % scale:0{decimals}d}"


def format_lat(lat_deg: float, decimals: int = 5) -> tuple[str, str]:
    """Latitude as NMEA ``(ddmm.mmmmm, N|S)`` fields (rounding carries into the degrees)."""
    if not -90.0 <= lat_deg <= 90.0:
        raise ValueError(f"latitude {lat_deg} out of [-90, 90]")
    return _format_dmm(lat_deg, 2, decimals), "S" if lat_deg < 0 else "N"


def format_lon(lon_deg: float, decimals: int = 5) -> tuple[str, str]:
    """Longitude as NMEA ``(dddmm.mmmmm, E|W)`` fields."""
    if not -180.0 <= lon_deg <= 180.0:
        raise ValueError(f"longitude {lon_deg} out of [-180, 180]")
    return _format_dmm(lon_deg, 3, decimals), "W" if lon_deg < 0 else "E"


def _opt(value) -> float | None:
    return None if value == "" or value is None else float(value)


def _dop(value) -> float | None:
    v = _opt(value)
    return v if v is not None and v > 0.0 else None


def _utc_us(t) -> int:
    return ((t.hour * 60 + t.minute) * 60 + t.second) * 1_000_000 + t.microsecond


class _Epoch:
    """Mutable accumulator of one epoch's sentences."""

    __slots__ = (
        "alt",
        "course",
        "date",
        "epe",
        "fix_mode",
        "gga_q",
        "hdop",
        "hpe",
        "invalid",
        "num_sats",
        "pdop",
        "pos",
        "pos_rank",
        "sep",
        "speed",
        "t_s",
        "utc_us",
        "valid_q",
        "vdop",
        "vpe",
        "vtg_course",
        "vtg_speed",
    )

    def __init__(self, t_s: float) -> None:
        self.t_s = t_s
        self.utc_us: int | None = None
        self.date = None
        self.pos: tuple[float, float] | None = None
        self.pos_rank = 9  # GGA 0 < RMC 1 < GLL 2: the best source of the position wins
        self.invalid = False
        self.gga_q: int | None = None
        self.valid_q = 0
        self.alt = self.sep = self.hdop = self.pdop = self.vdop = None
        self.num_sats = self.fix_mode = None
        self.speed = self.course = self.vtg_speed = self.vtg_course = None
        self.hpe = self.vpe = self.epe = None

    def set_pos(self, rank: int, lat, lon) -> None:
        if lat != "" and lon != "" and rank < self.pos_rank:
            self.pos, self.pos_rank = (float(lat), float(lon)), rank

    def to_fix(self) -> GpsFix:
        quality = self.gga_q if self.gga_q is not None else self.valid_q
        ok = not self.invalid and quality > 0 and self.pos is not None
        speed = self.speed if self.speed is not None else self.vtg_speed
        course = self.course if self.course is not None else self.vtg_course
        return GpsFix(
            t_s=self.t_s,
            utc_s=None if self.utc_us is None else self.utc_us / 1e6,
            date=None if self.date is None else self.date.isoformat(),
            lat_deg=self.pos[0] if ok else None,
            lon_deg=self.pos[1] if ok else None,
            alt_m=self.alt if ok else None,
            geoid_sep_m=self.sep,
            quality=quality if ok else 0,
            fix_mode=self.fix_mode,
            num_sats=self.num_sats,
            hdop=self.hdop,
            pdop=self.pdop,
            vdop=self.vdop,
            speed_m_s=speed if ok else None,
            course_deg=(course % 360.0) if ok and course is not None else None,
            hpe_m=self.hpe,
            vpe_m=self.vpe,
            epe_m=self.epe,
        )


class NmeaReader:
    """Streaming NMEA reader: ``feed(bytes, t_s)`` returns the epochs completed by those bytes.

    ``t_s`` (loop clock, s) stamps the sentences completed in that chunk; a fix's ``t_s`` is the
    stamp of its epoch's first sentence. The reader never raises on input.
    """

    def __init__(self, max_line: int = MAX_LINE) -> None:
        self.max_line = int(max_line)
        self.stats = NmeaStats()
        self._buf = b""
        self._discarding = False  # dropping the rest of an overlong line
        self._epoch: _Epoch | None = None
        self._last_date = None  # (date, utc_us) of the last dated epoch, carried forward
        self._out: list[GpsFix] = []

    # ---- framing -------------------------------------------------------------------------------
    def feed(self, data: bytes, t_s: float = 0.0) -> list[GpsFix]:
        """Consume bytes; return the fixes of the epochs they complete (possibly none)."""
        self._out = out = []
        if not data:
            return out
        buf = self._buf + bytes(data)
        parts = _EOL.split(buf)
        tail = parts.pop()
        for line in parts:
            if self._discarding:
                line = self._end_discard(line)
            if line:
                self._line(line, t_s)
        if len(tail) > self.max_line:
            if not self._discarding:
                self.stats.rejected["too_long"] += 1
            cut = tail.rfind(b"$")
            if cut > 0 and len(tail) - cut <= self.max_line:
                tail, self._discarding = tail[cut:], False  # a fresh sentence after the junk
            else:
                tail, self._discarding = b"", True
        self._buf = tail
        return out

    def flush(self) -> list[GpsFix]:
        """End of stream: decode a last unterminated line and emit the open epoch."""
        self._out = out = []
        tail, self._buf = self._buf, b""
        if self._discarding:
            tail = self._end_discard(tail)
        if tail:
            self._line(tail, self._epoch.t_s if self._epoch else 0.0)
        self._close()
        return out

    def _end_discard(self, line: bytes) -> bytes:
        """The end of an overlong line: keep only what starts at a ``$`` (a sentence after the junk)."""
        self._discarding = False
        cut = line.find(b"$")
        return b"" if cut < 0 else line[cut:]

    def _line(self, line: bytes, t_s: float) -> None:
        start = line.find(b"$")
        if start != 0:
            head = line if start < 0 else line[:start]
            if start < 0 and head.lstrip().startswith(b"#"):
                self.stats.comments += 1
                return
            if head.strip():
                self.stats.rejected["garbage"] += 1  # stray bytes (kept out of the sentence after them)
            if start < 0:
                return
        for seg in line[start + 1 :].split(b"$"):
            if len(seg) >= self.max_line:
                self.stats.rejected["too_long"] += 1
            else:
                self._sentence(seg, t_s)

    def _sentence(self, seg: bytes, t_s: float) -> None:
        rej = self.stats.rejected
        star = seg.rfind(b"*")
        if star < 0:
            rej["no_checksum"] += 1
            return
        body, given = seg[:star], seg[star + 1 : star + 3]
        try:
            ok = len(given) == 2 and int(given, 16) == reduce(xor, body, 0)
        except ValueError:
            ok = False
        if not ok:
            rej["checksum"] += 1
            return
        if seg[star + 3 :].strip():
            rej["garbage"] += 1  # junk after a valid checksum; the sentence itself is intact
        try:
            text = body.decode("ascii")
        except UnicodeDecodeError:
            rej["parse"] += 1
            return
        addr, _, rest = text.partition(",")
        if not _ADDR.fullmatch(addr):
            rej["parse"] += 1
            return
        talker, msgid = ("P", addr[1:]) if addr[0] == "P" else (addr[:2], addr[2:])
        spec = _USED.get(msgid)
        if spec is None:
            if msgid in _KNOWN:
                self.stats.ignored[msgid] += 1
            else:
                rej["unknown"] += 1
            return
        payload = rest.split(",")
        try:
            self._decode(talker, msgid, payload, spec, t_s)
        except Exception as exc:  # pynmeagps raises several types (NMEATypeError, ValueError ...)
            log.debug("unparsable %s: %s", addr, exc)
            rej["parse"] += 1
            return
        self.stats.sentences[msgid] += 1

    # ---- decoding --------------------------------------------------------------------------------
    def _decode(self, talker: str, msgid: str, payload: list[str], spec, t_s: float) -> None:
        min_len, attrs = spec
        if len(payload) < min_len:
            raise _FieldError(f"truncated {msgid}: {len(payload)} fields")
        msg = NMEAMessage(talker, msgid, GET, payload=payload, validate=0, checksum="00")
        vals = {}
        for name, idx in attrs:
            value = getattr(msg, name, "")
            if value == "" and payload[idx].strip():
                raise _FieldError(f"{msgid}.{name} = {payload[idx]!r}")
            vals[name] = value
        if msgid in _HEMI:
            ns, ew = _HEMI[msgid]
            lat_raw, lon_raw = payload[ns - 1], payload[ew - 1]
            if (lat_raw and payload[ns] not in ("N", "S")) or (lon_raw and payload[ew] not in ("E", "W")):
                raise _FieldError(f"{msgid} hemisphere {payload[ns]!r}/{payload[ew]!r}")
            if (lat_raw and float(lat_raw) % 100.0 >= 60.0) or (lon_raw and float(lon_raw) % 100.0 >= 60.0):
                raise _FieldError(f"{msgid} minutes >= 60")
            lat, lon = vals["lat"], vals["lon"]
            if (lat != "" and abs(lat) > 90.0) or (lon != "" and abs(lon) > 180.0):
                raise _FieldError(f"{msgid} position out of range")
        ep = self._epoch_for(vals.get("time", ""), t_s)
        mode = getattr(msg, "posMode", "")
        if mode == "N":
            ep.invalid = True
        if msgid == "GGA":
            ep.gga_q = int(msg.quality)
            ep.invalid |= ep.gga_q == 0
            ep.set_pos(0, vals["lat"], vals["lon"])
            ep.num_sats = int(msg.numSV) if payload[6].strip() else None
            ep.alt, ep.sep = _opt(vals["alt"]), _opt(vals["sep"])
            ep.hdop = _dop(vals["HDOP"]) or ep.hdop
        elif msgid in ("RMC", "GLL"):
            status = msg.status
            if status not in ("A", "V"):
                raise _FieldError(f"{msgid} status {status!r}")
            if status == "V":
                ep.invalid = True
            else:
                ep.valid_q = max(ep.valid_q, 2 if mode == "D" else 1)
            ep.set_pos(1 if msgid == "RMC" else 2, vals["lat"], vals["lon"])
            if msgid == "RMC":
                spd = _opt(vals["spd"])
                ep.speed = None if spd is None else spd * KNOT_M_S
                ep.course = _opt(vals["cog"])
                if vals["date"] != "":
                    self._set_date(ep, vals["date"])
        elif msgid == "VTG":
            kmh, kn = _opt(vals["sogk"]), _opt(vals["sogn"])
            ep.vtg_speed = kmh / 3.6 if kmh is not None else (None if kn is None else kn * KNOT_M_S)
            ep.vtg_course = _opt(vals["cogt"])
        elif msgid == "GSA":
            nav = payload[1].strip()
            if nav not in ("", "1", "2", "3"):
                raise _FieldError(f"GSA mode {nav!r}")
            if ep.fix_mode is None and nav:
                ep.fix_mode = int(nav)
            ep.pdop = ep.pdop or _dop(vals["PDOP"])
            ep.vdop = ep.vdop or _dop(vals["VDOP"])
            ep.hdop = ep.hdop or _dop(vals["HDOP"])
        elif msgid == "ZDA":
            if payload[1].strip() and payload[2].strip() and payload[3].strip():
                self._set_date(ep, datetime.date(int(msg.year), int(msg.month), int(msg.day)))
        elif msgid == "GRME":
            ep.hpe, ep.vpe, ep.epe = _opt(vals["HPE"]), _opt(vals["VPE"]), _opt(vals["EPE"])

    def _set_date(self, ep: _Epoch, date) -> None:
        ep.date = date
        if ep.utc_us is not None:
            self._last_date = (date, ep.utc_us)

    def _epoch_for(self, t, t_s: float) -> _Epoch:
        """The epoch a sentence belongs to; a new UTC time closes the open epoch."""
        ep = self._epoch
        if t == "":
            if ep is None:
                ep = self._epoch = _Epoch(t_s)
            return ep
        utc = _utc_us(t)
        if ep is not None and ep.utc_us is not None and ep.utc_us != utc:
            self._close()
            ep = None
        if ep is None:
            ep = self._epoch = _Epoch(t_s)
        if ep.utc_us is None:
            ep.utc_us = utc
            last = self._last_date
            if ep.date is None and last is not None and utc >= last[1]:
                ep.date = last[0]  # same day as the last dated epoch (no midnight in between)
        return ep

    def _close(self) -> None:
        ep, self._epoch = self._epoch, None
        if ep is None:
            return
        if ep.date is not None and ep.utc_us is not None:
            self._last_date = (ep.date, ep.utc_us)
        fix = ep.to_fix()
        self.stats.epochs += 1
        self.stats.fixes += fix.has_fix
        self._out.append(fix)


def read_nmea_file(path: str | Path, chunk_size: int = 65536) -> tuple[list[GpsFix], NmeaStats]:
    """Decode a whole NMEA log; raises NmeaSourceError when it cannot be opened."""
    reader = NmeaReader()
    fixes: list[GpsFix] = []
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(chunk_size):
                fixes += reader.feed(chunk, 0.0)
    except OSError as exc:
        raise NmeaSourceError(f"cannot read NMEA file {path}: {exc.strerror or exc}") from exc
    fixes += reader.flush()
    return fixes, reader.stats


class LatestFix:
    """Hands the 10 Hz loop the latest epoch of a 5 Hz receiver and its age (§2.8).

    ``latest(now_s)`` returns ``(fix, now_s - fix.t_s)``, or ``(None, inf)`` before the first epoch;
    the same fix is returned on every tick until a newer one arrives, so the loop sees its age grow.
    """

    def __init__(self) -> None:
        self._fix: GpsFix | None = None
        self._valid: GpsFix | None = None

    def update(self, fix: GpsFix) -> None:
        """Record a new epoch (older ones than the current are ignored)."""
        if self._fix is None or fix.t_s >= self._fix.t_s:
            self._fix = fix
            if fix.has_fix:
                self._valid = fix

    def latest(self, now_s: float) -> tuple[GpsFix | None, float]:
        """The latest epoch (with or without a fix) and its age in seconds."""
        return (None, math.inf) if self._fix is None else (self._fix, now_s - self._fix.t_s)

    def latest_valid(self, now_s: float) -> tuple[GpsFix | None, float]:
        """The latest epoch that had a position fix, and its age in seconds."""
        return (None, math.inf) if self._valid is None else (self._valid, now_s - self._valid.t_s)
