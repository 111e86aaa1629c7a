"""Garmin GPS 18 (5 Hz) driver: NMEA 0183 in, :class:`classic.types.GpsFix` out (§2.8).

Decoding is :class:`classic.gps.nmea.NmeaReader` (one fix per epoch, never raises on bytes) and
:class:`classic.gps.nmea.LatestFix` (latest epoch and its age for the 10 Hz loop). At start the driver can
configure the receiver with Garmin's proprietary input sentences, as laid out in the *GPS 18
Technical Specifications* (Garmin 190-00307-00 rev. D, §4.1.3 PGRMC and §4.1.5 PGRMO; the GPS 18x
document 190-00879-08 has the same layout):

- ``$PGRMO,<1>,<2>`` output sentence enable: ``<1>`` target sentence (``GPGGA`` ...), ``<2>`` mode
  0 = disable it, 1 = enable it, 2 = disable all output sentences, 3 = enable all (except GPALM).
  So ``$PGRMO,,2`` then ``$PGRMO,GPGGA,1`` ... leaves exactly the thesis' sentences GGA, RMC, VTG,
  GSA and PGRME.
- ``$PGRMC,<1>,...,<14>`` sensor configuration, stored in non-volatile memory; a null field means
  "no change". ``<1>`` fix mode (A automatic, 2 2D only, 3 3D only), ``<9>`` differential mode
  (A automatic, D differential only), ``<10>`` NMEA baud rate (3 = 4800, 4 = 9600, 5 = 19200,
  6 = 300, 7 = 600, 8 = 38400 on the 5 Hz model). The receiver answers a PGRMC with its current
  configuration as a ``$PGRMC`` sentence, also when it did not accept it (an erroneous PGRMC echoes
  the values unchanged), and each accepted one is a write of its non-volatile memory.
- ``$PGRMCE`` asks for the current configuration (answered with a ``$PGRMC`` sentence).

At open the driver therefore asks ``$PGRMCE`` first, compares the fields it manages (fix mode,
differential mode, baud if ``device_baud``) and writes PGRMC only when one differs, then asks again to
verify; a receiver still differing after the write is logged as an error (``config_state``).
On the GPS 18-5Hz ``$PGRME`` (estimated position error) is not output at all (rev. D Table 2: "PC
and LVC only"): when fixes come without it the driver says so once in the log, and the localiser's
accuracy comes from HDOP (``classic.localization.conf.gps_sigma_m``).

The GPS 18-5Hz sends at 5 Hz whatever PGRMC1's output time says; the factory baud rate of the 5 Hz
model is 19200 (the 1 Hz PC/LVC models: 4800).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field

from classic.gps.nmea import LatestFix, NmeaReader, checksum, nmea_sentence
from classic.types import GpsFix
from deploy.drivers.base import BackoffConf, Device, DriverConfigError, Opener, check_common

log = logging.getLogger(__name__)

THESIS_SENTENCES = ("GPGGA", "GPRMC", "GPVTG", "GPGSA", "PGRME")
"""The sentences the thesis' loop uses (§2.8)."""
PGRMC_BAUD_CODES = {4800: 3, 9600: 4, 19200: 5, 300: 6, 600: 7, 38400: 8}
"""PGRMC field 10 (GPS 18x tech. spec. §4.1.3; 38400 on the 5 Hz model only)."""
PGRMC_FIELDS = 14
PGRMC_FIX, PGRMC_DIFF, PGRMC_BAUD = 0, 8, 9
"""Indices (0-based) of the PGRMC fields the driver manages."""
_PGRMC = re.compile(rb"\$(PGRMC,[^*\r\n]*)\*([0-9A-Fa-f]{2})")
PGRME_WAIT_S = 2.0
"""Fixes without PGRME for this long -> logged once: accuracy from HDOP."""
READBACK_TIMEOUT_S = 2.0
READBACK_TRIES = 3


def pgrmo(sentence: str, mode: int) -> str:
    """``$PGRMO,<sentence>,<mode>*hh\\r\\n``; mode 0 disable, 1 enable, 2 disable all, 3 enable all."""
    if mode not in (0, 1, 2, 3):
        raise DriverConfigError(f"PGRMO mode must be 0..3, got {mode}")
    if mode in (0, 1) and not sentence:
        raise DriverConfigError("PGRMO modes 0/1 need a target sentence")
    return nmea_sentence(f"PGRMO,{sentence},{mode}")


def output_config(sentences: tuple[str, ...] = THESIS_SENTENCES) -> list[str]:
    """Sentences that make the receiver output exactly ``sentences``: disable all, enable each."""
    for s in sentences:
        if not (s.isascii() and s.isalnum() and s.isupper() and 5 <= len(s) <= 6):
            raise DriverConfigError(f"not an NMEA sentence name: {s!r}")
    return [pgrmo("", 2)] + [pgrmo(s, 1) for s in sentences]


def pgrmce() -> str:
    """``$PGRMCE*hh``: ask the receiver for its current PGRMC configuration."""
    return nmea_sentence("PGRMCE")


def pgrmc_differences(fields: list[str], wanted: list[str]) -> list[str]:
    """Names of the managed PGRMC fields where ``fields`` (read back) differs from ``wanted`` (non-null)."""
    names = {PGRMC_FIX: "fix mode", PGRMC_DIFF: "differential mode", PGRMC_BAUD: "baud code"}
    out = []
    for i, name in names.items():
        if wanted[i] and (i >= len(fields) or fields[i] != wanted[i]):
            out.append(f"{name} {fields[i] if i < len(fields) else '?'} (want {wanted[i]})")
    return out


def pgrmc(fix_mode: str | None = "A", differential_mode: str | None = "A", baud: int | None = None) -> str:
    """A PGRMC sentence setting only the given fields (others null = unchanged)."""
    fields = [""] * PGRMC_FIELDS
    if fix_mode is not None:
        if fix_mode not in ("A", "2", "3"):
            raise DriverConfigError(f"PGRMC fix mode must be A, 2 or 3, got {fix_mode!r}")
        fields[0] = fix_mode
    if differential_mode is not None:
        if differential_mode not in ("A", "D"):
            raise DriverConfigError(f"PGRMC differential mode must be A or D, got {differential_mode!r}")
        fields[8] = differential_mode
    if baud is not None:
        if baud not in PGRMC_BAUD_CODES:
            raise DriverConfigError(f"PGRMC baud must be one of {sorted(PGRMC_BAUD_CODES)}, got {baud}")
        fields[9] = str(PGRMC_BAUD_CODES[baud])
    return nmea_sentence("PGRMC," + ",".join(fields))


@dataclass(frozen=True)
class GpsConf:
    """Garmin GPS 18-5Hz on a serial port."""

    port: str = "/dev/ttyUSB0"
    baud: int = 19200
    """Host baud rate; the GPS 18-5Hz factory default is 19200."""
    rx_timeout_s: float = 1.0
    """No valid sentence for this long (5 epochs at 5 Hz) -> not healthy."""
    configure: bool = True
    """At every open: PGRMO output selection, PGRMC read back and written only when it differs."""
    sentences: tuple[str, ...] = THESIS_SENTENCES
    fix_mode: str = "A"
    differential_mode: str = "A"
    """A = use WAAS/DGPS when available (the thesis' receiver had WAAS, §2.10)."""
    device_baud: int | None = None
    """If set, PGRMC also writes this NMEA baud rate into the receiver (then set ``baud`` to match)."""
    backoff: BackoffConf = field(default_factory=BackoffConf)

    def __post_init__(self) -> None:
        check_common(self.port, self.baud, self.rx_timeout_s, (*PGRMC_BAUD_CODES, 1200, 2400))
        output_config(self.sentences)
        pgrmc(self.fix_mode, self.differential_mode, self.device_baud)


class GarminGps(Device):
    """Reads NMEA from the receiver; ``poll`` returns the completed :class:`GpsFix` epochs.

    A fix is emitted when the next epoch's first sentence arrives (up to one 5 Hz period of lag), as
    :class:`NmeaReader` does. ``latest(now_s)`` hands the loop the newest epoch and its age.
    """

    name = "gps"

    def __init__(self, conf: GpsConf | None = None, opener: Opener | None = None) -> None:
        self.conf = conf or GpsConf()
        super().__init__(self.conf.port, self.conf.baud, self.conf.rx_timeout_s, self.conf.backoff, opener)
        self.reader = NmeaReader()
        self.fixes = LatestFix()
        self.config_echoed = False
        """A ``$PGRMC`` configuration sentence came back since the last open."""
        self.config_state = "not configured"
        """``verified`` (read back equal), ``written`` (awaiting the read-back), ``mismatch: ...``,
        ``no answer to $PGRMCE`` or ``not configured``."""
        self.pgrmc_writes = 0
        self.pgrme_seen = False
        self._no_pgrme_since: float | None = None
        self._pgrme_logged = False
        self._cfg_buf = b""
        self._readback_sent_s: float | None = None
        self._readback_tries = 0
        self._seen_sentences = 0
        self._rejected_before = 0

    def wanted_pgrmc(self) -> str:
        c = self.conf
        return pgrmc(c.fix_mode, c.differential_mode, c.device_baud)

    def config_sentences(self) -> list[str]:
        """The sentences sent at open: the PGRMO output selection, then the PGRMC read-back request."""
        return [*output_config(self.conf.sentences), pgrmce()]

    def _on_open(self, now_s: float) -> None:
        self._cfg_buf = b""
        self.config_echoed = False
        self._readback_tries = 0
        self._readback_sent_s = None
        if self.conf.configure:
            self.config_state = "reading back"
            self._write("".join(self.config_sentences()).encode("ascii"), now_s)
            self._readback_sent_s = now_s
            self._readback_tries = 1

    def _on_tick(self, now_s: float) -> None:
        waiting = self.config_state in ("reading back", "written")
        if waiting and self._readback_sent_s is not None and now_s - self._readback_sent_s >= READBACK_TIMEOUT_S:
            if self._readback_tries >= READBACK_TRIES:
                self.config_state = "no answer to $PGRMCE"
                self._readback_sent_s = None
                log.error("gps: the receiver does not answer $PGRMCE: its configuration is not verified")
            else:
                self._readback_tries += 1
                self._readback_sent_s = now_s
                self._write(pgrmce().encode("ascii"), now_s)

    def _pgrmc_reply(self, body: bytes, now_s: float) -> None:
        self.config_echoed = True
        if not self.conf.configure or self.config_state not in ("reading back", "written"):
            return
        fields = body.decode("ascii", "replace").split(",")[1:]
        wanted = self.wanted_pgrmc()[1:].split("*")[0].split(",")[1:]
        diff = pgrmc_differences(fields, wanted)
        if not diff:
            self.config_state = "verified"
            log.info("gps: PGRMC read back as configured (%s)", ",".join(fields))
        elif self.config_state == "reading back":
            self.config_state = "written"
            self.pgrmc_writes += 1
            log.warning("gps: receiver's PGRMC differs (%s): writing it", "; ".join(diff))
            self._write((self.wanted_pgrmc() + pgrmce()).encode("ascii"), now_s)
            self._readback_sent_s, self._readback_tries = now_s, 1
        else:
            self.config_state = "mismatch: " + "; ".join(diff)
            log.error("gps: PGRMC not accepted by the receiver: %s", "; ".join(diff))

    def _scan_config(self, data: bytes, now_s: float) -> None:
        buf = self._cfg_buf + data
        end = 0
        for m in _PGRMC.finditer(buf):
            end = m.end()
            if checksum(m.group(1)) == int(m.group(2), 16):
                self._pgrmc_reply(m.group(1), now_s)
        start = buf.rfind(b"$", end)
        self._cfg_buf = buf[start:] if start >= 0 and len(buf) - start < 120 else b""  # a sentence cut in two

    def _note_pgrme(self, fixes: list[GpsFix], now_s: float) -> None:
        for fix in fixes:
            if fix.hpe_m is not None:
                self.pgrme_seen = True
        if self.pgrme_seen or self._pgrme_logged or not fixes:
            return
        if self._no_pgrme_since is None:
            self._no_pgrme_since = now_s
        elif now_s - self._no_pgrme_since >= PGRME_WAIT_S:
            self._pgrme_logged = True
            log.warning(
                "gps: no $PGRME from the receiver (a GPS 18-5Hz does not output it): position accuracy from HDOP"
            )

    def _on_bytes(self, data: bytes, now_s: float) -> list[GpsFix]:
        self._scan_config(data, now_s)
        fixes = self.reader.feed(data, now_s)
        self._note_pgrme(fixes, now_s)
        seen = sum(self.reader.stats.sentences.values()) + sum(self.reader.stats.ignored.values())
        if seen > self._seen_sentences:
            self._seen_sentences = seen
            self._mark_rx(now_s)
        for fix in fixes:
            self.fixes.update(fix)
        return fixes

    def latest(self, now_s: float) -> tuple[GpsFix | None, float]:
        """The newest epoch and its age in seconds (``(None, inf)`` before the first)."""
        return self.fixes.latest(now_s)

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected NMEA lines by reason (checksum, garbage ...) since the last open."""
        return self.reader.stats.rejected_dict()

    @property
    def errors(self) -> int:
        return self.io_errors + self._rejected_total

    @property
    def _rejected_total(self) -> int:
        return sum(self.reader.stats.rejected.values()) + self._rejected_before

    def _drop_port(self, why: str) -> None:
        # a half line from before the disconnect is junk: new reader, but keep the rejection count
        self._rejected_before += sum(self.reader.stats.rejected.values())
        self.reader = NmeaReader()
        self._seen_sentences = 0
        super()._drop_port(why)
