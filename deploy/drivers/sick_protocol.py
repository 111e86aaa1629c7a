"""SICK LMS 2xx binary telegram protocol (RS-232/RS-422), host and device sides, pure bytes.

References used (byte layouts, codes and the CRC routine):

- SICK, *LMS 2xx Laser Measurement Systems, Telegrams for Configuring and Operating* (telegram
  listing): frame ``STX(02h) ADR LEN_L LEN_H CMD DATA... [STATUS] CRC_L CRC_H``; ADR is the LMS
  address (00h, broadcast) from host to LMS and ``ADR | 80h`` from LMS to host; LEN counts CMD, DATA
  and STATUS (replies only); the CRC covers STX through the last data/status byte, sent low byte first,
  and is the manual's C routine ``CreateCRC`` (shift register, generator 8005h, computed over pairs of
  bytes) reproduced exactly in :func:`crc16`. The LMS acknowledges each received telegram with one
  ACK byte (06h) or NAK (15h) before its reply telegram.
- sicktoolbox (Derenick and Miller, BSD; ``SickLMS.hh``, ``SickLMSMessage.hh``,
  ``SickLMSBufferMonitor.cc``): CRC16_GEN_POL 0x8005 and MKSHORT, host address 0x80 on replies,
  password ``SICK_LMS``, operating modes (00h installation, 24h stream all values, 25h values on
  request), baud codes (40h 38400, 41h 19200, 42h 9600, 48h 500 k), maximum payload 812 bytes, and
  the value flags of the default measuring mode (8/80 m, fields A, B, dazzle: bits 0-12 range, bit 13
  field A, bit 14 field B, bit 15 dazzle).
- Player's ``sicklms200`` driver (Gerkey et al., GPL; ``server/drivers/laser/sicklms200.cc``): the
  same CreateCRC, reply header ``02 80``, measured-values reply B0h read as a count word (low 14 bits
  count, bits 14-15 units) followed by ``count`` little-endian words.

- sicktoolbox ``SickLMS2xx.cc`` / ``SickLMS2xx.hh`` (start-up and configuration): the LMS
  configuration block read with 74h (reply F4h) and written with 77h (reply F7h, data[0] = 1
  accepted; only in installation mode), block byte 5 = measuring mode, byte 6 = measuring units
  (``_parseSickConfigProfile``); the range masks of the measuring modes (8/80 m modes 1FFFh, 16 m
  modes 3FFFh, 32 m modes 7FFFh: in the 16 / 32 m modes bits 13-14 are range bits, not flags);
  timeouts (1 s per message, 3 s for a mode switch, 15 s for a configuration write), a 250 ms sleep
  after a baud switch, and the stream stopped (25h) before a variant change "since the Sick stops
  sending data if the variant is reset midstream".

Commands used: 20h mode change (reply A0h, data[0] = 0 success, 1 bad password, 2 LMS fault),
3Bh variant (angle and resolution as two little-endian words, resolution in 1/100°; reply BBh,
data[0] = 1 accepted, then the angle and resolution), 74h / 77h configuration, B0h measured values.
The LMS answers a telegram it does not accept with 92h (not acknowledged) and announces a power-up
with a 90h telegram (its type and version as text).
Measured values of 8183 (1FF7h) and above are the LMS' error codes (value above maximum, dazzle,
signal-to-noise too small, not valid ...), not ranges: they, zero and flagged dazzle are *unknown*
beams (NaN in :attr:`ScanValues.ranges_m`), never "free".
Units: count-word bits 14-15 = 00 cm, 01 mm.

Status byte (last byte of every reply): bits 0-2 = 0 no error, 1 info, 2 warning, 3 error, 4 fatal
error; bit 5 (20h) restart; bit 7 (80h) pollution of the front window (:func:`status_problem`).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

STX = 0x02
ACK = 0x06
NAK = 0x15
REPLY_FLAG = 0x80
MAX_PAYLOAD = 812
"""Largest LEN an LMS 2xx sends (sicktoolbox SICK_LMS_MSG_PAYLOAD_MAX_LEN)."""

CMD_MODE = 0x20
CMD_VARIANT = 0x3B
CMD_GET_CONFIG = 0x74
CMD_SET_CONFIG = 0x77
REPLY_MODE = 0xA0
REPLY_VARIANT = 0xBB
REPLY_VALUES = 0xB0
REPLY_GET_CONFIG = 0xF4
REPLY_SET_CONFIG = 0xF7
REPLY_POWER_ON = 0x90
REPLY_REFUSED = 0x92

MODE_INSTALLATION = 0x00
MODE_CONTINUOUS_ALL = 0x24
MODE_REQUEST = 0x25
BAUD_MODES = {38400: 0x40, 19200: 0x41, 9600: 0x42, 500000: 0x48}
PASSWORD = b"SICK_LMS"

RANGE_MASK = 0x1FFF
FIRST_ERROR_VALUE = 0x1FF7
"""Values >= 8183 are error codes, never ranges (in the 8/80 m modes, cm and mm)."""
ERROR_CODES = 9
"""The top ``ERROR_CODES`` values of a mode's range mask are error codes (1FF7h..1FFFh in 8 m modes)."""
MEASURING_MODES: dict[int, tuple[int, str]] = {
    0x00: (0x1FFF, "8/80 m, fields A B, dazzle"),
    0x01: (0x1FFF, "8/80 m, reflector bits"),
    0x02: (0x1FFF, "8/80 m, fields A B C"),
    0x03: (0x3FFF, "16 m, reflector bits"),
    0x04: (0x3FFF, "16 m, fields A B"),
    0x05: (0x7FFF, "32 m, reflector bit"),
    0x06: (0x7FFF, "32 m, field A"),
    0x0F: (0x7FFF, "32 m, immediate"),
}
"""Measuring mode (configuration block byte 5) -> (range mask, description) (sicktoolbox)."""
CONFIG_MODE_BYTE = 5
CONFIG_UNITS_BYTE = 6
CONFIG_BLOCK_LEN = 32
"""Length of the LMS 200's configuration block (74h reply data / 77h request data)."""
STATUS_SEVERITY = ("no error", "info", "warning", "error", "fatal error")
STATUS_RESTART = 0x20
STATUS_POLLUTION = 0x80
FLAG_FIELD_A = 0x2000
FLAG_FIELD_B = 0x4000
FLAG_DAZZLE = 0x8000
UNITS_CM = 0
UNITS_MM = 1
UNIT_SCALE_M = {UNITS_CM: 0.01, UNITS_MM: 0.001}


def crc16(data: bytes) -> int:
    """SICK's documented CreateCRC: 16-bit shift register, generator 8005h, over byte pairs."""
    crc = 0
    prev = 0
    for byte in data:
        if crc & 0x8000:
            crc = ((crc & 0x7FFF) << 1) ^ 0x8005
        else:
            crc = (crc << 1) & 0xFFFF
        crc ^= byte | (prev << 8)  # MKSHORT(abData[0], abData[1]): current byte low, previous high
        prev = byte
    return crc


def encode_telegram(address: int, payload: bytes) -> bytes:
    """``STX ADR LEN CMD DATA [STATUS] CRC``; ``payload`` = command byte, data and (replies) status."""
    if not 1 <= len(payload) <= MAX_PAYLOAD:
        raise ValueError(f"payload length {len(payload)} outside 1..{MAX_PAYLOAD}")
    head = bytes([STX, address & 0xFF]) + struct.pack("<H", len(payload)) + bytes(payload)
    return head + struct.pack("<H", crc16(head))


# ---- host -> LMS requests -------------------------------------------------------------------------
def request_mode(mode: int, address: int = 0, password: bytes = PASSWORD) -> bytes:
    """20h mode change; installation mode (00h) carries the 8-byte password."""
    data = bytes([CMD_MODE, mode])
    if mode == MODE_INSTALLATION:
        data += password
    return encode_telegram(address, data)


def request_baud(baud: int, address: int = 0) -> bytes:
    """20h with 40h/41h/42h/48h: change the LMS baud rate for this session."""
    if baud not in BAUD_MODES:
        raise ValueError(f"LMS 2xx baud rates: {sorted(BAUD_MODES)}, not {baud}")
    return request_mode(BAUD_MODES[baud], address)


def request_variant(angle_deg: int = 180, resolution_cdeg: int = 100, address: int = 0) -> bytes:
    """3Bh variant: scanning angle (100 or 180°) and resolution (25, 50, 100 = 0.25/0.5/1°)."""
    return encode_telegram(address, struct.pack("<BHH", CMD_VARIANT, angle_deg, resolution_cdeg))


def request_config(address: int = 0) -> bytes:
    """74h: read the LMS configuration block (reply F4h)."""
    return encode_telegram(address, bytes([CMD_GET_CONFIG]))


def request_set_config(block: bytes, address: int = 0) -> bytes:
    """77h: write a configuration block (EEPROM; installation mode only; reply F7h)."""
    return encode_telegram(address, bytes([CMD_SET_CONFIG]) + bytes(block))


def with_measuring(block: bytes, mode: int, units: int) -> bytes:
    """``block`` (as read with 74h) with its measuring mode and units bytes replaced."""
    out = bytearray(block)
    out[CONFIG_MODE_BYTE], out[CONFIG_UNITS_BYTE] = mode, units
    return bytes(out)


def status_problem(status: int) -> tuple[int, str]:
    """``(severity, text)`` of a reply's status byte: severity 0 ok, 1 info, 2 warning, 3 error, 4 fatal.

    Pollution of the front window counts as an error (the scanner no longer sees reliably); the
    restart bit as a warning.
    """
    severity = status & 0x07
    words = [STATUS_SEVERITY[severity] if severity < len(STATUS_SEVERITY) else f"status code {severity}"]
    if status & STATUS_POLLUTION:
        words.append("front window polluted")
        severity = max(severity, 3)
    if status & STATUS_RESTART:
        words.append("restart flag")
        severity = max(severity, 2)
    if severity == 0:
        return 0, "no error"
    return severity, ", ".join(w for w in words if w != "no error")


# ---- LMS -> host replies (device side, for the virtual chair) --------------------------------------
def encode_reply(command: int, data: bytes = b"", status: int = 0x00, address: int = 0) -> bytes:
    """A reply telegram from the LMS at ``address`` (sent as ``address | 80h``) with its status byte."""
    return encode_telegram(address | REPLY_FLAG, bytes([command]) + bytes(data) + bytes([status]))


def encode_scan_reply(
    ranges: Sequence[int] | np.ndarray,
    units: int = UNITS_MM,
    flags: Sequence[int] | np.ndarray | None = None,
    status: int = 0x00,
    address: int = 0,
    mask: int = RANGE_MASK,
) -> bytes:
    """B0h measured values: ``ranges`` in the unit (mm or cm, 0..``mask``), optional flag bits per value."""
    values = np.asarray(ranges, dtype=np.int64)
    if values.ndim != 1 or values.size > 0x3FFF or np.any((values < 0) | (values > mask)):
        raise ValueError(f"ranges must be a 1-D sequence of 0..{mask}")
    words = values.copy()
    if flags is not None:
        words |= np.asarray(flags, dtype=np.int64) & ~mask & 0xFFFF
    count_word = values.size | (units << 14)
    data = struct.pack("<H", count_word) + words.astype("<u2").tobytes()
    return encode_reply(REPLY_VALUES, data, status, address)


# ---- parsing ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Telegram:
    """One framed telegram: its address byte, command, data and (replies) status byte."""

    address: int
    command: int
    data: bytes
    status: int | None = None
    size: int = field(default=0, compare=False)
    """Bytes of the whole frame on the wire (STX to CRC)."""
    trailing: int = field(default=0, compare=False)
    """Bytes that had arrived after this frame's last byte when it was parsed (for its time stamp)."""


@dataclass(frozen=True)
class Handshake:
    """A lone ACK (06h) or NAK (15h) byte outside a telegram."""

    ack: bool


@dataclass
class ParserStats:
    telegrams: int = 0
    acks: int = 0
    naks: int = 0
    crc_errors: int = 0
    bad_headers: int = 0
    garbage_bytes: int = 0

    @property
    def rejected(self) -> int:
        """Frames thrown away (bad CRC or impossible header); garbage bytes are counted apart."""
        return self.crc_errors + self.bad_headers


@dataclass
class TelegramParser:
    """Streaming frame parser: resynchronises on STX after garbage, drops bad-CRC frames, never raises.

    ``address`` is the address byte expected (``0x80 | lms`` for replies read by the host, the LMS
    address for requests read by the emulator); ``has_status`` says whether the last payload byte is a
    status byte. A false STX inside garbage costs one dropped byte, never a lost good frame.
    """

    address: int = REPLY_FLAG
    has_status: bool = True
    stats: ParserStats = field(default_factory=ParserStats)
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> list[Telegram | Handshake]:
        out: list[Telegram | Handshake] = []
        buf = self._buf
        buf += data
        i = 0
        n = len(buf)
        while i < n:
            b = buf[i]
            if b != STX:
                if b == ACK:
                    self.stats.acks += 1
                    out.append(Handshake(True))
                elif b == NAK:
                    self.stats.naks += 1
                    out.append(Handshake(False))
                else:
                    self.stats.garbage_bytes += 1
                i += 1
                continue
            if n - i < 4:
                break  # wait for the header
            length = buf[i + 2] | (buf[i + 3] << 8)
            if buf[i + 1] != self.address or length < (2 if self.has_status else 1) or length > MAX_PAYLOAD:
                self.stats.bad_headers += 1
                self.stats.garbage_bytes += 1
                i += 1
                continue
            end = i + 4 + length + 2
            if end > n:
                break  # wait for the rest of the frame
            frame = bytes(buf[i:end])
            if crc16(frame[:-2]) != (frame[-2] | (frame[-1] << 8)):
                self.stats.crc_errors += 1
                self.stats.garbage_bytes += 1
                i += 1  # the real frame may start inside this one
                continue
            payload = frame[4:-2]
            if self.has_status:
                out.append(Telegram(frame[1], payload[0], payload[1:-1], payload[-1], len(frame), n - end))
            else:
                out.append(Telegram(frame[1], payload[0], payload[1:], None, len(frame), n - end))
            self.stats.telegrams += 1
            i = end
        del buf[:i]
        return out


@dataclass(frozen=True)
class ScanValues:
    """A decoded B0h reply: raw range values, their flag bits, units and the metric ranges."""

    raw: np.ndarray
    flags: np.ndarray
    units: int
    ranges_m: np.ndarray
    """Ranges in metres; unknown beams (error codes, dazzle, zero) are NaN; a return beyond
    ``max_range_m`` reads ``max_range_m`` (seen, free up to there)."""
    no_return: np.ndarray
    """True where the beam is unknown (NaN)."""


def decode_scan(telegram: Telegram, max_range_m: float, measuring_mode: int = 0x00) -> ScanValues | None:
    """Decode a B0h telegram's values in ``measuring_mode`` (its range mask; :data:`MEASURING_MODES`);
    ``None`` if it is not one, its units are unknown or its length disagrees with its count."""
    if telegram.command != REPLY_VALUES or len(telegram.data) < 2:
        return None
    mask = MEASURING_MODES[measuring_mode][0]
    count_word = telegram.data[0] | (telegram.data[1] << 8)
    count = count_word & 0x3FFF
    units = (count_word >> 14) & 0x3
    if units not in UNIT_SCALE_M or len(telegram.data) < 2 + 2 * count:
        return None
    words = np.frombuffer(telegram.data, dtype="<u2", count=count, offset=2).astype(np.int64)
    raw = words & mask
    flags = words & ~mask & 0xFFFF
    dazzled = ((flags & FLAG_DAZZLE) != 0) if mask == RANGE_MASK and measuring_mode == 0x00 else False
    unknown = (raw >= mask + 1 - ERROR_CODES) | (raw == 0) | dazzled
    ranges = np.minimum(raw * UNIT_SCALE_M[units], max_range_m)
    ranges = np.where(unknown, np.nan, ranges)
    return ScanValues(raw, flags, units, ranges, np.asarray(unknown, dtype=bool))


POWER_ON_TEXT = b"LMS200;30106    V02.10 "
"""Data of the emulator's 90h power-on telegram (type and firmware version, as the LMS announces them)."""


class SickDeviceEmulator:
    """The LMS side of the protocol, for tests and the virtual chair: requests in, ACK + replies out.

    Understands 20h (mode change: installation with password, 24h/25h, baud codes), 3Bh (variant),
    74h / 77h (configuration block: measuring mode and units). ``scan_bytes(ranges)`` returns a B0h
    telegram while continuous output (24h) is on, else ``b""``. ``baud`` is the LMS' current session
    baud rate (a baud change applies after its reply is sent). ``status`` is the status byte of every
    reply (set it to emulate warnings, errors, pollution).

    ``strict`` behaves as a real LMS where the lenient default does not: a variant change while
    streaming stops the stream (sicktoolbox: "the Sick stops sending data if the variant is reset
    midstream"), a 77h outside installation mode and an unknown command are answered 92h.
    :meth:`power_on` returns the 90h telegram and puts the LMS in its power-up state; requests that
    arrive before ``boot_until_s`` (see :meth:`feed`) get no answer.
    """

    def __init__(
        self,
        address: int = 0,
        baud: int = 9600,
        units: int = UNITS_MM,
        measuring_mode: int = 0x00,
        strict: bool = False,
        power_up_mode: int = MODE_REQUEST,
    ) -> None:
        if measuring_mode not in MEASURING_MODES:
            raise ValueError(f"unknown measuring mode {measuring_mode:#04x}")
        self.address = address
        self.baud = baud
        self.power_up_baud = baud
        self.power_up_mode = power_up_mode
        self.strict = strict
        self.mode = power_up_mode
        self.angle_deg = 180
        self.resolution_cdeg = 100
        self.status = 0x00
        self.config_block = bytearray(CONFIG_BLOCK_LEN)
        self.config_block[CONFIG_MODE_BYTE], self.config_block[CONFIG_UNITS_BYTE] = measuring_mode, units
        self.config_writes = 0
        self.boot_until_s = -math.inf
        self.parser = TelegramParser(address=address, has_status=False)
        self.requests: list[Telegram] = []
        self.refused: list[int] = []

    @property
    def units(self) -> int:
        return self.config_block[CONFIG_UNITS_BYTE]

    @property
    def measuring_mode(self) -> int:
        return self.config_block[CONFIG_MODE_BYTE]

    def power_on(self, now_s: float = 0.0, boot_s: float = 0.0) -> bytes:
        """Power-up: back at the power-up baud and mode, deaf for ``boot_s``; returns the 90h telegram."""
        self.baud, self.mode = self.power_up_baud, self.power_up_mode
        self.boot_until_s = now_s + boot_s
        self.parser = TelegramParser(address=self.address, has_status=False)
        return encode_reply(REPLY_POWER_ON, POWER_ON_TEXT, self.status, self.address)

    def feed(self, data: bytes, now_s: float | None = None) -> bytes:
        """Consume host bytes; return what the LMS sends back (ACK/NAK and reply telegrams)."""
        out = bytearray()
        booting = now_s is not None and now_s < self.boot_until_s
        for item in self.parser.feed(data):
            if isinstance(item, Telegram) and not booting:
                self.requests.append(item)
                out += self._answer(item)
        return bytes(out)

    def _reply(self, command: int, data: bytes) -> bytes:
        return bytes([ACK]) + encode_reply(command, data, self.status, self.address)

    def _refuse(self, t: Telegram) -> bytes:
        self.refused.append(t.command)
        return self._reply(REPLY_REFUSED, bytes([t.command]))

    def _answer(self, t: Telegram) -> bytes:
        if t.command == CMD_MODE and t.data:
            mode = t.data[0]
            if mode == MODE_INSTALLATION:
                ok = t.data[1:] == PASSWORD
                if ok:
                    self.mode = mode
                return self._reply(REPLY_MODE, bytes([0 if ok else 1]))
            bauds = {code: baud for baud, code in BAUD_MODES.items()}
            if mode in bauds:
                reply = self._reply(REPLY_MODE, b"\x00")
                self.baud = bauds[mode]
                return reply
            if mode in (MODE_CONTINUOUS_ALL, MODE_REQUEST):
                self.mode = mode
                return self._reply(REPLY_MODE, b"\x00")
            return self._reply(REPLY_MODE, b"\x02")
        if t.command == CMD_VARIANT and len(t.data) == 4:
            angle, res = struct.unpack("<HH", t.data)
            ok = (angle, res) in ((100, 25), (100, 50), (100, 100), (180, 50), (180, 100))
            if ok:
                self.angle_deg, self.resolution_cdeg = angle, res
            if self.strict and self.mode == MODE_CONTINUOUS_ALL:
                self.mode = MODE_REQUEST  # the real LMS stops streaming on a variant change midstream
            return self._reply(REPLY_VARIANT, bytes([1 if ok else 0]) + struct.pack("<HH", angle, res))
        if t.command == CMD_GET_CONFIG and not t.data:
            return self._reply(REPLY_GET_CONFIG, bytes(self.config_block))
        if t.command == CMD_SET_CONFIG and len(t.data) == CONFIG_BLOCK_LEN:
            if self.strict and self.mode != MODE_INSTALLATION:
                return self._refuse(t)
            ok = t.data[CONFIG_MODE_BYTE] in MEASURING_MODES and t.data[CONFIG_UNITS_BYTE] in UNIT_SCALE_M
            if ok:
                self.config_block = bytearray(t.data)
                self.config_writes += 1
            return self._reply(REPLY_SET_CONFIG, bytes([1 if ok else 0]) + bytes(self.config_block))
        if self.strict:
            return self._refuse(t)
        return bytes([NAK])

    def scan_bytes(self, ranges: Sequence[int] | np.ndarray, flags=None) -> bytes:
        """A B0h measured-values telegram of ``ranges`` (in the LMS' unit) if streaming, else b""."""
        if self.mode != MODE_CONTINUOUS_ALL:
            return b""
        mask = MEASURING_MODES[self.measuring_mode][0]
        values = np.minimum(np.asarray(ranges, dtype=np.int64), mask)
        return encode_scan_reply(values, self.units, flags, self.status, self.address, mask)
