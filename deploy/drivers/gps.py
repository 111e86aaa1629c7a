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
  6 = 300, 7 = 600, 8 = 38400 on the 5 Hz model). The receiver echoes a PGRMC it accepted.

The GPS 18-5Hz sends at 5 Hz whatever PGRMC1's output time says; the factory baud rate of the 5 Hz
model is 19200 (the 1 Hz PC/LVC models: 4800).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from classic.gps.nmea import LatestFix, NmeaReader, nmea_sentence
from classic.types import GpsFix
from deploy.drivers.base import BackoffConf, Device, DriverConfigError, Opener, check_common

log = logging.getLogger(__name__)

THESIS_SENTENCES = ("GPGGA", "GPRMC", "GPVTG", "GPGSA", "PGRME")
"""The sentences the thesis' loop uses (§2.8)."""
PGRMC_BAUD_CODES = {4800: 3, 9600: 4, 19200: 5, 300: 6, 600: 7, 38400: 8}
"""PGRMC field 10 (GPS 18x tech. spec. §4.1.3; 38400 on the 5 Hz model only)."""
PGRMC_FIELDS = 14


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
    """Send PGRMO/PGRMC at every open (harmless when already set: they are idempotent)."""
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
        self._tail = b""
        self._seen_sentences = 0
        self._rejected_before = 0

    def config_sentences(self) -> list[str]:
        """The sentences sent at open: PGRMC first, then the PGRMO output selection."""
        c = self.conf
        return [pgrmc(c.fix_mode, c.differential_mode, c.device_baud), *output_config(c.sentences)]

    def _on_open(self, now_s: float) -> None:
        self._tail = b""
        self.config_echoed = False
        if self.conf.configure:
            self._write("".join(self.config_sentences()).encode("ascii"), now_s)

    def _on_bytes(self, data: bytes, now_s: float) -> list[GpsFix]:
        if not self.config_echoed:
            window = self._tail + data
            self.config_echoed = b"$PGRMC," in window
            self._tail = window[-8:]
        fixes = self.reader.feed(data, now_s)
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
