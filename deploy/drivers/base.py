"""The small interface every serial device driver implements, and its reconnect/health machinery.

A :class:`Device` owns one serial port, opened through ``serial.serial_for_url(url, baudrate,
timeout=0)`` so a real tty, a pseudo-terminal of the virtual chair and pyserial's ``loop://`` all work
unchanged. The 10 Hz runtime calls :meth:`Device.poll` every tick: it never blocks and never raises on
what the device sends. A port that fails to open, or whose read/write raises (the USB adapter was
pulled), is closed and retried with exponential backoff; :meth:`Device.health` says how it goes.

Subclasses implement ``_on_open(now_s)`` (send the device's start-up configuration), ``_on_bytes(data,
now_s)`` (decode, return the new samples) and optionally ``_on_tick(now_s)`` (periodic requests).
Only a configuration mistake raises (:class:`DriverConfigError`, a :class:`ConfigError`).
"""

from __future__ import annotations

import abc
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from classic.errors import ConfigError

log = logging.getLogger(__name__)

READ_CHUNK = 4096
"""Most bytes taken from the port per read call (poll loops until the port is drained or a cap)."""
MAX_READ_PER_POLL = 64 * 1024
"""Bytes read per poll at most, so one poll stays short even on a flooding device."""


class DriverConfigError(ConfigError):
    """A driver configuration is invalid (bad baud rate, geometry, calibration ...)."""


class PortLike(Protocol):
    """What a driver needs of a pyserial port (``serial.Serial`` and the URL handlers have it)."""

    baudrate: int

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...

    def close(self) -> None: ...


Opener = Callable[[str, int], PortLike]
"""``opener(url, baudrate) -> port``; raises (``SerialException``/``OSError``) when it cannot open."""


def serial_opener(url: str, baudrate: int) -> PortLike:
    """Open ``url`` with ``serial.serial_for_url(url, baudrate, timeout=0)`` (non-blocking reads)."""
    import serial  # pyserial

    return serial.serial_for_url(url, baudrate=baudrate, timeout=0, write_timeout=0.5)


@dataclass(frozen=True)
class Health:
    """A device's state for the runtime's watchdog and the logs.

    ``ok`` is true while the port is open, the device has sent valid data within its timeout and
    (where it has one) its start-up configuration has been acknowledged.
    """

    ok: bool
    last_rx_s: float | None
    """Time (loop clock, s) of the last *valid* message, ``None`` before the first."""
    errors: int
    """Rejected frames/lines (bad CRC, checksum, garbage) plus I/O errors, since construction."""
    reconnects: int
    """Successful re-opens after a failure (the first open is not counted)."""
    detail: str = ""


@dataclass(frozen=True)
class BackoffConf:
    """Reconnect timing: wait ``min_s``, doubling after each failure up to ``max_s``."""

    min_s: float = 0.5
    max_s: float = 8.0

    def __post_init__(self) -> None:
        if not (self.min_s > 0 and self.max_s >= self.min_s):
            raise DriverConfigError(f"backoff: need 0 < min_s <= max_s, got {self.min_s}, {self.max_s}")


def check_common(port: str, baud: int, rx_timeout_s: float, allowed_bauds: tuple[int, ...] = ()) -> None:
    """Validate the fields every driver config has; raise :class:`DriverConfigError`."""
    if not isinstance(port, str) or not port:
        raise DriverConfigError("port: need a device path or pyserial URL")
    if baud <= 0 or (allowed_bauds and baud not in allowed_bauds):
        allowed = f" (one of {', '.join(map(str, allowed_bauds))})" if allowed_bauds else ""
        raise DriverConfigError(f"baud: {baud} is not supported{allowed}")
    if not rx_timeout_s > 0:
        raise DriverConfigError(f"rx_timeout_s must be > 0, got {rx_timeout_s}")


class Device(abc.ABC):
    """Base of the serial drivers: open/close, non-blocking poll, reconnect with backoff, health.

    ``port_url``/``baud`` come from the subclass' config; ``rx_timeout_s`` is how long without a valid
    message before the device counts as silent (not ok).
    """

    name = "device"

    def __init__(
        self,
        port_url: str,
        baud: int,
        rx_timeout_s: float,
        backoff: BackoffConf | None = None,
        opener: Opener | None = None,
    ) -> None:
        self.port_url = port_url
        self.baud = int(baud)
        self.rx_timeout_s = float(rx_timeout_s)
        self.backoff = backoff or BackoffConf()
        self._opener = opener or serial_opener
        self._port: Any = None
        self._opened_once = False
        self._wanted = False
        self._retry_at_s = -math.inf
        self._delay_s = self.backoff.min_s
        self._opened_at_s: float | None = None
        self.last_rx_s: float | None = None
        self.io_errors = 0
        self.reconnects = 0
        self._detail = "closed"

    # ---- public interface ----------------------------------------------------------------------
    def open(self, now_s: float = 0.0) -> bool:
        """Try to open the port now and send the start-up configuration; True if it opened.

        A failure is not raised: the device is marked unhealthy and :meth:`poll` retries with backoff.
        """
        self._wanted = True
        return self._try_open(now_s)

    def close(self) -> None:
        """Close the port and stop reconnecting."""
        self._wanted = False
        self._drop_port("closed")

    @property
    def is_open(self) -> bool:
        return self._port is not None

    def poll(self, now_s: float) -> list:
        """Read what the port has (never blocks, never raises on bytes); return the new samples."""
        if self._port is None:
            if self._wanted and now_s >= self._retry_at_s:
                self._try_open(now_s)
            if self._port is None:
                return []
        out: list = []
        total = 0
        while total < MAX_READ_PER_POLL:
            try:
                data = self._port.read(READ_CHUNK)
            except Exception as exc:  # pyserial raises SerialException/OSError; a fake port anything
                self._io_failure(now_s, f"read failed: {exc}")
                return out
            if not data:
                break
            total += len(data)
            out.extend(self._on_bytes(bytes(data), now_s))
            if len(data) < READ_CHUNK:
                break
        if self._port is not None:
            self._on_tick(now_s)
        return out

    def health(self, now_s: float) -> Health:
        """The device's health at ``now_s`` (loop clock)."""
        ok, detail = self._health_state(now_s)
        return Health(ok, self.last_rx_s, self.errors, self.reconnects, detail)

    @property
    def errors(self) -> int:
        """I/O errors plus protocol rejections (subclasses add theirs)."""
        return self.io_errors

    # ---- for subclasses ------------------------------------------------------------------------
    def _on_open(self, now_s: float) -> None:  # noqa: B027 (an optional hook: most devices need none)
        """Send the start-up configuration (called after every successful open)."""

    @abc.abstractmethod
    def _on_bytes(self, data: bytes, now_s: float) -> list:
        """Parse the bytes of one read into the device's messages (never raises on bad bytes)."""

    def _on_tick(self, now_s: float) -> None:  # noqa: B027 (an optional hook)
        """Periodic work after the reads of one poll (requests, retries)."""

    def _configured(self) -> tuple[bool, str]:
        """Whether the start-up configuration is complete (``(True, "")`` if there is none)."""
        return True, ""

    def _mark_rx(self, now_s: float) -> None:
        """Record that a valid message arrived."""
        self.last_rx_s = now_s

    def _write(self, data: bytes, now_s: float) -> bool:
        """Write to the port; an exception drops the port (reconnect later). True if written."""
        if self._port is None:
            return False
        try:
            self._port.write(data)
        except Exception as exc:
            self._io_failure(now_s, f"write failed: {exc}")
            return False
        return True

    def _set_baud(self, baud: int, now_s: float) -> None:
        """Change the host side's baud rate (after the device acknowledged its own change)."""
        if self._port is None:
            return
        try:
            self._port.baudrate = int(baud)
        except Exception as exc:
            self._io_failure(now_s, f"baud change failed: {exc}")

    # ---- internals -----------------------------------------------------------------------------
    def _try_open(self, now_s: float) -> bool:
        if self._port is not None:
            return True
        try:
            port = self._opener(self.port_url, self.baud)
        except Exception as exc:
            self._schedule_retry(now_s, f"cannot open {self.port_url}: {exc}")
            return False
        self._port = port
        self._opened_at_s = now_s
        self._delay_s = self.backoff.min_s
        if self._opened_once:
            self.reconnects += 1
            log.info("%s: reopened %s (reconnect %d)", self.name, self.port_url, self.reconnects)
        self._opened_once = True
        self._detail = "open"
        self._on_open(now_s)
        return self._port is not None

    def _schedule_retry(self, now_s: float, why: str) -> None:
        self._retry_at_s = now_s + self._delay_s
        log.warning("%s: %s; retry in %.1f s", self.name, why, self._delay_s)
        self._delay_s = min(self._delay_s * 2.0, self.backoff.max_s)
        self._detail = why

    def _io_failure(self, now_s: float, why: str) -> None:
        self.io_errors += 1
        self._drop_port(why)
        if self._wanted:
            self._schedule_retry(now_s, why)

    def _drop_port(self, why: str) -> None:
        port, self._port = self._port, None
        self._opened_at_s = None
        self._detail = why
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a vanished device may fail too; nothing to do about it
                log.debug("%s: close failed", self.name, exc_info=True)

    def _health_state(self, now_s: float) -> tuple[bool, str]:
        if self._port is None:
            return False, self._detail
        configured, why = self._configured()
        if not configured:
            return False, why
        if self.last_rx_s is None:
            return False, "no valid data yet"
        age = now_s - self.last_rx_s
        if age > self.rx_timeout_s:
            return False, f"silent for {age:.2f} s (timeout {self.rx_timeout_s:.2f} s)"
        return True, "ok"
