"""SICK LMS 2xx driver: binary telegrams in, :class:`classic.types.LaserScan` out (App. C).

At every open the driver runs the start-up sequence of the telegram listing, one request at a time,
each waiting for its reply (ACK alone is not enough) with a timeout and retries:

1. baud change (20h 40h/41h/42h/48h) when the session baud differs from the LMS' power-up rate; the
   host switches only after the LMS' A0h reply. Tries alternate between the power-up and the session
   rate, so an LMS left at the session rate by a previous run (host restart, cable pulled) is found.
2. variant 3Bh (scan angle, resolution), e.g. 180° at 1° = 181 values.
3. mode 20h 24h: continuous output of all measured values (B0h telegrams, ~75 Hz on RS-422 500 k,
   fewer at 38400 on RS-232: one 181-value telegram is 370 bytes = 96 ms).

Beam ``i`` is at ``start + i * resolution`` counter-clockwise from the chair's right (SICK's own
convention, as :class:`LaserScan`); error codes and dazzled values are reported as ``max_range_m``.
Protocol details and references: :mod:`deploy.drivers.sick_protocol`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from classic.types import LaserScan
from deploy.drivers import sick_protocol as sp
from deploy.drivers.base import BackoffConf, Device, DriverConfigError, Opener, check_common

log = logging.getLogger(__name__)

PACED_ABOVE_BAUD = 38400
BYTE_INTERVAL_S = 60e-6
"""Above 38400 baud (RS-422, 500 k) the LMS needs >= 55 us between received bytes (sicktoolbox
DEFAULT_SICK_LMS_BYTE_INTERVAL; Player's sicklms200 writes byte by byte 60 us apart): requests are paced."""

VARIANTS = {(100, 0.25), (100, 0.5), (100, 1.0), (180, 0.5), (180, 1.0)}
"""(scan angle °, resolution °) an LMS 2xx accepts."""


@dataclass(frozen=True)
class SickConf:
    """SICK LMS 2xx on a serial port (RS-232 up to 38400, RS-422 for 500 k)."""

    port: str = "/dev/ttyUSB1"
    baud: int = 38400
    """Session baud rate the driver switches the LMS to (RS-232 maximum)."""
    power_up_baud: int = 9600
    """The LMS' rate after power-up (factory: 9600)."""
    address: int = 0x00
    scan_angle_deg: int = 180
    resolution_deg: float = 1.0
    max_range_m: float = 8.0
    """Range reported for no return; 8 m in the default mm mode (80 m in cm mode)."""
    set_variant: bool = True
    rx_timeout_s: float = 0.5
    reply_timeout_s: float = 1.0
    """Wait for a configuration reply (sicktoolbox: 1 s per message, up to 3 s for a mode switch)."""
    backoff: BackoffConf = field(default_factory=BackoffConf)

    def __post_init__(self) -> None:
        check_common(self.port, self.baud, self.rx_timeout_s, tuple(sp.BAUD_MODES))
        if self.power_up_baud not in sp.BAUD_MODES:
            raise DriverConfigError(f"power_up_baud: {self.power_up_baud} is not an LMS 2xx baud rate")
        if (self.scan_angle_deg, self.resolution_deg) not in VARIANTS:
            raise DriverConfigError(
                f"LMS variant {self.scan_angle_deg}°/{self.resolution_deg}° not one of {sorted(VARIANTS)}"
            )
        if not 0 <= self.address <= 0x7F:
            raise DriverConfigError(f"address must be 0..127, got {self.address}")
        if not (self.max_range_m > 0 and self.reply_timeout_s > 0):
            raise DriverConfigError("max_range_m and reply_timeout_s must be > 0")

    @property
    def beam_count(self) -> int:
        return round(self.scan_angle_deg / self.resolution_deg) + 1

    def angles_rad(self) -> np.ndarray:
        """Beam angles CCW from the chair's right; a 100° field is centred ahead (40°..140°)."""
        start = (180 - self.scan_angle_deg) / 2.0
        return np.deg2rad(start + self.resolution_deg * np.arange(self.beam_count))


@dataclass
class _Step:
    name: str
    request: bytes
    reply: int
    host_bauds: tuple[int, ...]
    """Host baud for try k is ``host_bauds[k % len]``."""
    switch_to: int | None = None
    """Host baud to switch to once this step is acknowledged."""


class SickLms(Device):
    """LMS 2xx driver; ``poll`` returns the new :class:`LaserScan` objects."""

    name = "sick"

    def __init__(self, conf: SickConf | None = None, opener: Opener | None = None) -> None:
        self.conf = conf or SickConf()
        super().__init__(self.conf.port, self.conf.power_up_baud, self.conf.rx_timeout_s, self.conf.backoff, opener)
        self.parser = sp.TelegramParser(address=sp.REPLY_FLAG | self.conf.address)
        self._angles = self.conf.angles_rad()
        self.bad_scans = 0
        self.config_failures = 0
        self.scans = 0
        self._steps: list[_Step] = []
        self._sent_at: float | None = None
        self._tries = 0
        self.session_baud = self.conf.power_up_baud

    def _plan(self) -> list[_Step]:
        c = self.conf
        steps = []
        if c.baud != c.power_up_baud:
            steps.append(
                _Step("baud", sp.request_baud(c.baud, c.address), sp.REPLY_MODE, (c.power_up_baud, c.baud), c.baud)
            )
        if c.set_variant:
            request = sp.request_variant(c.scan_angle_deg, round(c.resolution_deg * 100), c.address)
            steps.append(_Step("variant", request, sp.REPLY_VARIANT, (c.baud,)))
        steps.append(_Step("continuous", sp.request_mode(sp.MODE_CONTINUOUS_ALL, c.address), sp.REPLY_MODE, (c.baud,)))
        return steps

    # ---- Device hooks ----------------------------------------------------------------------------
    def _on_open(self, now_s: float) -> None:
        self.parser = sp.TelegramParser(address=sp.REPLY_FLAG | self.conf.address, stats=self.parser.stats)
        self.session_baud = self.conf.power_up_baud
        self._steps = self._plan()
        self._tries = 0
        self._send_step(now_s)

    def _on_bytes(self, data: bytes, now_s: float) -> list[LaserScan]:
        scans: list[LaserScan] = []
        for item in self.parser.feed(data):
            if isinstance(item, sp.Handshake):
                if not item.ack and self._steps:
                    self._sent_at = -math.inf  # NAK: resend at the next tick
                continue
            self._mark_rx(now_s)
            if item.command == sp.REPLY_VALUES:
                scan = self._to_scan(item, now_s)
                if scan is not None:
                    scans.append(scan)
            elif self._steps and item.command == self._steps[0].reply:
                self._reply(item, now_s)
        return scans

    def _on_tick(self, now_s: float) -> None:
        if self._steps and self._sent_at is not None and now_s - self._sent_at >= self.conf.reply_timeout_s:
            self._tries += 1
            self.config_failures += 1
            log.warning("sick: no reply to %s (try %d)", self._steps[0].name, self._tries)
            self._send_step(now_s)

    def _configured(self) -> tuple[bool, str]:
        if self._steps:
            return False, f"configuring: {self._steps[0].name} (try {self._tries + 1})"
        return True, ""

    @property
    def errors(self) -> int:
        return self.io_errors + self.parser.stats.rejected + self.bad_scans

    # ---- internals -------------------------------------------------------------------------------
    def _send_step(self, now_s: float) -> None:
        if not self._steps:
            self._sent_at = None
            return
        step = self._steps[0]
        baud = step.host_bauds[self._tries % len(step.host_bauds)]
        if baud != self.session_baud:
            self._set_baud(baud, now_s)
            self.session_baud = baud
        self._sent_at = now_s
        if self.session_baud > PACED_ABOVE_BAUD:
            for i in range(len(step.request)):  # ~1 ms for a short request: acceptable in a poll
                if not self._write(step.request[i : i + 1], now_s):
                    return
                deadline = time.perf_counter() + BYTE_INTERVAL_S
                while time.perf_counter() < deadline:
                    pass
        else:
            self._write(step.request, now_s)

    def _reply(self, t: sp.Telegram, now_s: float) -> None:
        step = self._steps[0]
        ok = bool(t.data) and (t.data[0] == 1 if step.reply == sp.REPLY_VARIANT else t.data[0] == 0)
        if not ok:
            self.config_failures += 1
            log.warning("sick: %s refused (reply data %s)", step.name, t.data.hex())
            self._tries += 1
            self._sent_at = -math.inf
            return
        log.info("sick: %s done", step.name)
        self._steps.pop(0)
        self._tries = 0
        if step.switch_to is not None and step.switch_to != self.session_baud:
            self._set_baud(step.switch_to, now_s)
            self.session_baud = step.switch_to
        self._send_step(now_s)

    def _to_scan(self, t: sp.Telegram, now_s: float) -> LaserScan | None:
        values = sp.decode_scan(t, self.conf.max_range_m)
        if values is None or values.ranges_m.size != self._angles.size:
            self.bad_scans += 1
            return None
        self.scans += 1
        return LaserScan(now_s, self._angles.copy(), values.ranges_m.astype(float), self.conf.max_range_m)
