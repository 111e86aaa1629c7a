"""SICK LMS 2xx driver: binary telegrams in, :class:`classic.types.LaserScan` out (App. C).

At every open (and whenever a streaming LMS falls silent, e.g. after a power cycle) the driver runs
the start-up sequence of sicktoolbox's ``SickLMS2xx::Initialize``, one request at a time, each waiting
for its reply (ACK alone is not enough), each step logged:

1. probe: 20h 25h (stop the stream, values on request) at each of the four LMS rates in turn, the
   power-up rate first, until one is answered (the LMS may stream at power-up, or still be at the
   session rate of a previous run);
2. baud change (20h 40h/41h/42h/48h) when the LMS' rate differs from the session rate; the host
   switches after the LMS' A0h reply and waits ``settle_s`` (sicktoolbox: 250 ms);
3. configuration read 74h: the measuring mode and units must be chair.yaml's; if not and
   ``write_config``, installation mode (20h 00h + password), 77h with the two bytes changed, back to
   25h; if not and not ``write_config``: refused, the scanner stays not healthy saying why;
4. variant 3Bh (scan angle, resolution), e.g. 180° at 1° = 181 values, with the stream stopped;
5. mode 20h 24h: continuous output of all measured values (3 s timeout: a mode switch can take that).

A step not answered within its timeout, or refused (its reply says so, or a 92h), is retried after
a delay doubling from ``settle_s`` to ``retry_max_s``. A 90h power-on telegram restarts the sequence.

Every reply's status byte is evaluated (:func:`~deploy.drivers.sick_protocol.status_problem`):
warning -> logged and shown in the health detail; error, fatal error or a polluted window -> the
scanner is not healthy (the runtime stops), the reason in the health detail, until a telegram with a
good status arrives. Every B0h telegram's units must be the configured ones (else rejected).

Beam ``i`` is at ``start + i * resolution`` counter-clockwise from the chair's right (SICK's own
convention, as :class:`LaserScan`). Unknown beams (error codes >= 8183, dazzle, zero) are NaN in
``ranges_m``, never "free"; a return beyond ``max_range_m`` reads ``max_range_m``.
A scan's time stamp is the end of its reception (the poll time less the bytes that arrived after it)
minus its transmission time at the current baud (10 bits a byte): a 181-value telegram is 372 bytes,
97 ms at 38400 baud.
Protocol details and references: :mod:`deploy.drivers.sick_protocol`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from classic.types import LaserScan
from deploy.drivers import sick_protocol as sp
from deploy.drivers.base import BackoffConf, Device, DriverConfigError, Opener, check_common

log = logging.getLogger(__name__)

PACED_ABOVE_BAUD = 38400
BYTE_INTERVAL_S = 60e-6
"""Above 38400 baud (RS-422, 500 k) the LMS needs >= 55 us between received bytes (sicktoolbox
DEFAULT_SICK_LMS_BYTE_INTERVAL; Player's sicklms200 writes byte by byte 60 us apart): requests are paced."""
BITS_PER_BYTE = 10
"""8N1 on the wire: start bit, 8 data bits, stop bit."""

VARIANTS = {(100, 0.25), (100, 0.5), (100, 1.0), (180, 0.5), (180, 1.0)}
"""(scan angle °, resolution °) an LMS 2xx accepts."""
UNITS = {"mm": sp.UNITS_MM, "cm": sp.UNITS_CM}


@dataclass(frozen=True)
class SickConf:
    """SICK LMS 2xx on a serial port (RS-232 up to 38400, RS-422 for 500 k)."""

    port: str = "/dev/ttyUSB1"
    baud: int = 38400
    """Session baud rate the driver switches the LMS to (RS-232 maximum)."""
    power_up_baud: int = 9600
    """The LMS' rate after power-up (factory: 9600); probed first."""
    address: int = 0x00
    scan_angle_deg: int = 180
    resolution_deg: float = 1.0
    max_range_m: float = 8.0
    """Longest range reported (a farther return reads this); 8 m in the default mm mode (80 m in cm)."""
    measuring_mode: int = 0x00
    """LMS measuring mode (sick_protocol.MEASURING_MODES); 00h = 8/80 m, fields A, B and dazzle."""
    units: Literal["mm", "cm"] = "mm"
    write_config: bool = True
    """Write measuring mode and units into the LMS (EEPROM) when they differ; false: refuse to run."""
    set_variant: bool = True
    rx_timeout_s: float = 0.5
    reply_timeout_s: float = 1.0
    """Wait for a reply (sicktoolbox: 1 s per message)."""
    mode_timeout_s: float = 3.0
    """Wait for a mode switch's reply (sicktoolbox: up to 3 s)."""
    config_timeout_s: float = 15.0
    """Wait for a 77h configuration write (sicktoolbox: 15 s)."""
    settle_s: float = 0.25
    """Pause after a baud switch (sicktoolbox: 250 ms); first retry delay."""
    retry_max_s: float = 4.0
    """Longest delay between retries of a start-up step (doubling from ``settle_s``)."""
    restart_after_s: float = 2.0
    """A configured LMS silent this long is probed and configured again (it may have been power-cycled)."""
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
        if self.measuring_mode not in sp.MEASURING_MODES:
            raise DriverConfigError(
                f"measuring_mode {self.measuring_mode:#04x}: not one of "
                + ", ".join(f"{m:#04x} ({d})" for m, (_, d) in sp.MEASURING_MODES.items())
            )
        if self.units not in UNITS:
            raise DriverConfigError(f"units must be mm or cm, got {self.units!r}")
        timings = ("max_range_m", "reply_timeout_s", "mode_timeout_s", "config_timeout_s", "settle_s", "retry_max_s")
        for name in (*timings, "restart_after_s"):
            if not getattr(self, name) > 0:
                raise DriverConfigError(f"{name} must be > 0, got {getattr(self, name)}")

    @property
    def beam_count(self) -> int:
        return round(self.scan_angle_deg / self.resolution_deg) + 1

    @property
    def units_code(self) -> int:
        return UNITS[self.units]

    def angles_rad(self) -> np.ndarray:
        """Beam angles CCW from the chair's right; a 100° field is centred ahead (40°..140°)."""
        start = (180 - self.scan_angle_deg) / 2.0
        return np.deg2rad(start + self.resolution_deg * np.arange(self.beam_count))


@dataclass
class _Step:
    name: str
    request: Callable[[], bytes]
    reply: int
    timeout_s: float
    host_bauds: tuple[int, ...]
    """Host baud for try k is ``host_bauds[k % len]``."""
    accept: Callable[[sp.Telegram], str | None]
    """Checks the reply; returns None if accepted, else why not."""
    switch_to: int | None = None
    """Host baud to switch to once this step is acknowledged."""


def _first_byte_is(value: int) -> Callable[[sp.Telegram], str | None]:
    def accept(t: sp.Telegram) -> str | None:
        return None if t.data[:1] == bytes([value]) else f"reply data {t.data[:8].hex()}"

    return accept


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
        self.refusals = 0
        self.scans = 0
        self.restarts = 0
        self.lms_baud: int | None = None
        """The rate the LMS answered the probe at."""
        self.session_baud = self.conf.power_up_baud
        self.status_fault: str | None = None
        self.units_fault: str | None = None
        """The last telegram came in other units than chair.yaml's (not cleared by its status byte: by a
        telegram in the right units, or a restart)."""
        """Why the latest status byte (or the units) makes the scanner unusable, None if it does not."""
        self.status_warning: str | None = None
        self.refused: str | None = None
        """Why the scanner is refused for good (a measuring-mode mismatch with ``write_config`` off)."""
        self._steps: list[_Step] = []
        self._sent_at: float | None = None
        self._send_at = -math.inf
        self._tries = 0
        self._config_block = b""
        self._insert_next: list[_Step] = []

    # ---- start-up plan -----------------------------------------------------------------------------
    def _probe_bauds(self) -> tuple[int, ...]:
        """Power-up rate first; once configured (a reconnect, a silence) the session rate first."""
        c = self.conf
        first = (c.baud, c.power_up_baud) if self.lms_baud is not None else (c.power_up_baud, c.baud)
        return tuple(dict.fromkeys((*first, *sorted(sp.BAUD_MODES))))

    def _stop_stream(self, name: str, bauds: tuple[int, ...]) -> _Step:
        c = self.conf
        timeout = c.reply_timeout_s if len(bauds) > 1 else c.mode_timeout_s  # a probe: 1 s per rate
        return _Step(name, lambda: sp.request_mode(sp.MODE_REQUEST, c.address), sp.REPLY_MODE, timeout, bauds, _ok_zero)

    def _plan(self) -> list[_Step]:
        return [self._stop_stream("probe", self._probe_bauds())]

    def _after_probe(self) -> list[_Step]:
        c = self.conf
        steps = []
        if self.lms_baud != c.baud:
            steps.append(
                _Step(
                    "baud",
                    lambda: sp.request_baud(c.baud, c.address),
                    sp.REPLY_MODE,
                    c.reply_timeout_s,
                    (self.session_baud, c.baud),  # a lost reply: the LMS may already be at the new rate
                    _ok_zero,
                    c.baud,
                )
            )
        steps.append(
            _Step(
                "read config",
                lambda: sp.request_config(c.address),
                sp.REPLY_GET_CONFIG,
                c.reply_timeout_s,
                (c.baud,),
                self._check_config,
            )
        )
        return steps

    def _after_config(self) -> list[_Step]:
        c = self.conf
        steps = []
        if c.set_variant:
            res = round(c.resolution_deg * 100)
            steps.append(
                _Step(
                    "variant",
                    lambda: sp.request_variant(c.scan_angle_deg, res, c.address),
                    sp.REPLY_VARIANT,
                    c.reply_timeout_s,
                    (c.baud,),
                    _first_byte_is(1),
                )
            )
        steps.append(
            _Step(
                "continuous",
                lambda: sp.request_mode(sp.MODE_CONTINUOUS_ALL, c.address),
                sp.REPLY_MODE,
                c.mode_timeout_s,
                (c.baud,),
                _ok_zero,
            )
        )
        return steps

    def _write_config_steps(self) -> list[_Step]:
        c = self.conf
        block = sp.with_measuring(self._config_block, c.measuring_mode, c.units_code)
        return [
            _Step(
                "installation mode",
                lambda: sp.request_mode(sp.MODE_INSTALLATION, c.address),
                sp.REPLY_MODE,
                c.mode_timeout_s,
                (c.baud,),
                _ok_zero,
            ),
            _Step(
                "write config",
                lambda: sp.request_set_config(block, c.address),
                sp.REPLY_SET_CONFIG,
                c.config_timeout_s,
                (c.baud,),
                self._check_written,
            ),
            self._stop_stream("leave installation mode", (c.baud,)),
        ]

    def _check_config(self, t: sp.Telegram) -> str | None:
        c = self.conf
        if len(t.data) <= sp.CONFIG_UNITS_BYTE:
            return f"configuration block too short ({len(t.data)} bytes)"
        self._config_block = bytes(t.data)
        mode, units = t.data[sp.CONFIG_MODE_BYTE], t.data[sp.CONFIG_UNITS_BYTE]
        log.info("sick: measuring mode %s, units %s", _mode_name(mode), _units_name(units))
        if mode == c.measuring_mode and units == c.units_code:
            return None
        why = (
            f"LMS measuring mode {_mode_name(mode)}, units {_units_name(units)}; chair.yaml wants "
            f"{_mode_name(c.measuring_mode)}, {c.units}"
        )
        if not c.write_config:
            self.refused = why + " and write_config is off: refused"
            log.error("sick: %s", self.refused)
        else:
            log.warning("sick: %s: writing the configuration", why)
            self._insert_next = self._write_config_steps()
        return None

    def _check_written(self, t: sp.Telegram) -> str | None:
        c = self.conf
        block = t.data[1:]
        if t.data[:1] != b"\x01" or len(block) <= sp.CONFIG_UNITS_BYTE:
            return f"configuration not accepted (reply data {t.data[:8].hex()})"
        if (block[sp.CONFIG_MODE_BYTE], block[sp.CONFIG_UNITS_BYTE]) != (c.measuring_mode, c.units_code):
            return "configuration read back differs from what was written"
        return None

    # ---- Device hooks ----------------------------------------------------------------------------
    def _on_open(self, now_s: float) -> None:
        self.session_baud = self.conf.power_up_baud
        self._restart(now_s, "open")

    def _restart(self, now_s: float, why: str) -> None:
        self.parser = sp.TelegramParser(address=sp.REPLY_FLAG | self.conf.address, stats=self.parser.stats)
        self._steps = self._plan()
        self._tries = 0
        self._send_at = now_s
        self._insert_next = []
        self.status_fault = self.units_fault = None
        log.info("sick: start-up (%s)", why)
        self._send_step(now_s)

    def _on_bytes(self, data: bytes, now_s: float) -> list[LaserScan]:
        scans: list[LaserScan] = []
        for item in self.parser.feed(data):
            if isinstance(item, sp.Handshake):
                # a NAK refuses the request; while probing rates a 15h byte is as likely line noise
                if not item.ack and self._steps and self._sent_at is not None and len(self._steps[0].host_bauds) == 1:
                    self._retry(now_s, "NAK")
                continue
            self._mark_rx(now_s)
            self._status(item.status if item.status is not None else 0)
            if item.command == sp.REPLY_POWER_ON:
                self.restarts += 1
                log.warning("sick: power-on telegram %r: configuring again", item.data.decode("ascii", "replace"))
                self.session_baud = self._port.baudrate if self._port is not None else self.session_baud
                self._restart(now_s, "LMS powered on")
            elif item.command == sp.REPLY_VALUES:
                scan = self._to_scan(item, now_s)
                if scan is not None:
                    scans.append(scan)
            elif item.command == sp.REPLY_REFUSED and self._steps:
                self.refusals += 1
                self._retry(now_s, f"refused (92h {item.data.hex()})")
            elif self._steps and item.command == self._steps[0].reply:
                self._reply(item, now_s)
        return scans

    def _on_tick(self, now_s: float) -> None:
        if self.refused:
            return
        if self._steps:
            if self._sent_at is None and now_s >= self._send_at:
                self._send_step(now_s)
            elif self._sent_at is not None and now_s - self._sent_at >= self._steps[0].timeout_s:
                self._retry(now_s, "no reply")
        elif self.last_rx_s is not None and now_s - self.last_rx_s >= self.conf.restart_after_s:
            self.restarts += 1
            self._restart(now_s, f"silent for {now_s - self.last_rx_s:.1f} s")

    def _configured(self) -> tuple[bool, str]:
        if self.refused:
            return False, self.refused
        if self._steps:
            return False, f"configuring: {self._steps[0].name} (try {self._tries + 1})"
        if self.status_fault:
            return False, f"LMS status: {self.status_fault}"
        if self.units_fault:
            return False, self.units_fault
        return True, ""

    def _health_state(self, now_s: float) -> tuple[bool, str]:
        ok, detail = super()._health_state(now_s)
        if ok and self.status_warning:
            return True, f"ok (LMS status: {self.status_warning})"
        return ok, detail

    @property
    def errors(self) -> int:
        return self.io_errors + self.parser.stats.rejected + self.bad_scans

    # ---- internals -------------------------------------------------------------------------------
    def _status(self, status: int) -> None:
        severity, text = sp.status_problem(status)
        fault = text if severity >= 3 else None
        warning = text if severity == 2 else None
        if fault != self.status_fault:
            (log.error if fault else log.info)("sick: status %s", fault or "good again")
        if warning != self.status_warning and warning:
            log.warning("sick: status %s", warning)
        self.status_fault, self.status_warning = fault, warning

    def _retry(self, now_s: float, why: str) -> None:
        step = self._steps[0]
        self._tries += 1
        self.config_failures += 1
        n = len(step.host_bauds)
        delay = 0.0  # the next rate of a probe at once; after a round of all, back off
        if self._tries % n == 0:
            delay = min(self.conf.settle_s * 2.0 ** ((self._tries - 1) // n), self.conf.retry_max_s)
        log.warning("sick: %s: %s (try %d); next try in %.2f s", step.name, why, self._tries, delay)
        self._sent_at = None
        self._send_at = now_s + delay
        if delay == 0.0:
            self._send_step(now_s)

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
        request = step.request()
        log.info("sick: %s at %d baud (try %d)", step.name, self.session_baud, self._tries + 1)
        if self.session_baud > PACED_ABOVE_BAUD:
            for i in range(len(request)):  # ~1 ms for a short request: acceptable in a poll
                if not self._write(request[i : i + 1], now_s):
                    return
                deadline = time.perf_counter() + BYTE_INTERVAL_S
                while time.perf_counter() < deadline:
                    pass
        else:
            self._write(request, now_s)

    def _reply(self, t: sp.Telegram, now_s: float) -> None:
        step = self._steps[0]
        why = step.accept(t) if t.data else "empty reply"
        if why is not None:
            self._retry(now_s, f"refused ({why})")
            return
        log.info("sick: %s done", step.name)
        self._steps.pop(0)
        self._tries = 0
        if step.name == "probe":
            self.lms_baud = self.session_baud
            log.info("sick: LMS answers at %d baud", self.session_baud)
            self._steps[:0] = self._after_probe()
        elif step.name == "read config":
            if self.refused:
                self._steps.clear()
                return
            self._steps[:0] = [*self._insert_next, *self._after_config()]
            self._insert_next = []
        self._sent_at = None
        self._send_at = now_s
        if step.switch_to is not None and step.switch_to != self.session_baud:
            self._set_baud(step.switch_to, now_s)
            self.session_baud = step.switch_to
            self._send_at = now_s + self.conf.settle_s
            return
        self._send_step(now_s)

    def _to_scan(self, t: sp.Telegram, now_s: float) -> LaserScan | None:
        c = self.conf
        values = sp.decode_scan(t, c.max_range_m, c.measuring_mode)
        if values is None or values.ranges_m.size != self._angles.size:
            self.bad_scans += 1
            return None
        if values.units != c.units_code:
            self.bad_scans += 1
            if self.units_fault is None:
                log.error("sick: scan in %s, chair.yaml wants %s", _units_name(values.units), c.units)
            self.units_fault = f"scan in {_units_name(values.units)}, chair.yaml wants {c.units}"
            return None
        if self.units_fault is not None:
            log.info("sick: scans in %s again", c.units)
            self.units_fault = None
        self.scans += 1
        byte_s = BITS_PER_BYTE / self.session_baud
        t_s = now_s - (t.trailing + t.size) * byte_s
        return LaserScan(t_s, self._angles.copy(), values.ranges_m.astype(float), c.max_range_m)


def _ok_zero(t: sp.Telegram) -> str | None:
    return None if t.data[:1] == b"\x00" else f"reply data {t.data[:8].hex()}"


def _mode_name(mode: int) -> str:
    d = sp.MEASURING_MODES.get(mode)
    return f"{mode:#04x} ({d[1]})" if d else f"{mode:#04x} (unknown)"


def _units_name(units: int) -> str:
    return {sp.UNITS_MM: "mm", sp.UNITS_CM: "cm"}.get(units, f"code {units}")
