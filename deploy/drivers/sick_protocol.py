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

Commands used: 20h mode change (reply A0h, data[0] = 0 success, 1 bad password, 2 LMS fault),
3Bh variant (angle and resolution as two little-endian words, resolution in 1/100°; reply BBh,
data[0] = 1 accepted, then the angle and resolution), B0h measured values.
Measured values of 8183 (1FF7h) and above are the LMS' error codes (value above maximum, dazzle,
signal-to-noise too small, not valid ...), not ranges: they and flagged dazzle mean "no return".
Units: count-word bits 14-15 = 00 cm, 01 mm.
"""

from __future__ import annotations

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
REPLY_MODE = 0xA0
REPLY_VARIANT = 0xBB
REPLY_VALUES = 0xB0

MODE_INSTALLATION = 0x00
MODE_CONTINUOUS_ALL = 0x24
MODE_REQUEST = 0x25
BAUD_MODES = {38400: 0x40, 19200: 0x41, 9600: 0x42, 500000: 0x48}
PASSWORD = b"SICK_LMS"

RANGE_MASK = 0x1FFF
FIRST_ERROR_VALUE = 0x1FF7
"""Values >= 8183 are error codes, never ranges (in cm and mm modes)."""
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
) -> bytes:
    """B0h measured values: ``ranges`` in the unit (mm or cm, 0..8191), optional flag bits per value."""
    values = np.asarray(ranges, dtype=np.int64)
    if values.ndim != 1 or values.size > 0x3FFF or np.any((values < 0) | (values > RANGE_MASK)):
        raise ValueError("ranges must be a 1-D sequence of 0..8191")
    words = values.copy()
    if flags is not None:
        words |= np.asarray(flags, dtype=np.int64) & ~RANGE_MASK & 0xFFFF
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
                out.append(Telegram(frame[1], payload[0], payload[1:-1], payload[-1]))
            else:
                out.append(Telegram(frame[1], payload[0], payload[1:]))
            self.stats.telegrams += 1
            i = end
        del buf[:i]
        return out


@dataclass(frozen=True)
class ScanValues:
    """A decoded B0h reply: raw 13-bit values, their flag bits, units and the metric ranges."""

    raw: np.ndarray
    flags: np.ndarray
    units: int
    ranges_m: np.ndarray
    """Ranges in metres; no return (error codes, dazzle, zero, beyond ``max_range_m``) -> max range."""
    no_return: np.ndarray


def decode_scan(telegram: Telegram, max_range_m: float) -> ScanValues | None:
    """Decode a B0h telegram's values; ``None`` if it is not one or its length disagrees with its count."""
    if telegram.command != REPLY_VALUES or len(telegram.data) < 2:
        return None
    count_word = telegram.data[0] | (telegram.data[1] << 8)
    count = count_word & 0x3FFF
    units = (count_word >> 14) & 0x3
    if units not in UNIT_SCALE_M or len(telegram.data) < 2 + 2 * count:
        return None
    words = np.frombuffer(telegram.data, dtype="<u2", count=count, offset=2).astype(np.int64)
    raw = words & RANGE_MASK
    flags = words & ~RANGE_MASK
    ranges = raw * UNIT_SCALE_M[units]
    dazzled = (flags & FLAG_DAZZLE) != 0
    no_return = (raw >= FIRST_ERROR_VALUE) | (raw == 0) | dazzled | (ranges > max_range_m)
    ranges = np.where(no_return, max_range_m, ranges)
    return ScanValues(raw, flags, units, ranges, no_return)


class SickDeviceEmulator:
    """The LMS side of the protocol, for tests and the virtual chair: requests in, ACK + replies out.

    Understands 20h (mode change: installation with password, 24h/25h, baud codes) and 3Bh (variant).
    ``scan_bytes(ranges)`` returns a B0h telegram while continuous output (24h) is on, else ``b""``.
    ``baud`` is the LMS' current session baud rate (a baud change applies after its reply is sent).
    """

    def __init__(self, address: int = 0, baud: int = 9600, units: int = UNITS_MM) -> None:
        self.address = address
        self.baud = baud
        self.units = units
        self.mode = MODE_REQUEST
        self.angle_deg = 180
        self.resolution_cdeg = 100
        self.parser = TelegramParser(address=address, has_status=False)
        self.requests: list[Telegram] = []

    def feed(self, data: bytes) -> bytes:
        """Consume host bytes; return what the LMS sends back (ACK/NAK and reply telegrams)."""
        out = bytearray()
        for item in self.parser.feed(data):
            if isinstance(item, Telegram):
                self.requests.append(item)
                out += self._answer(item)
        return bytes(out)

    def _answer(self, t: Telegram) -> bytes:
        if t.command == CMD_MODE and t.data:
            mode = t.data[0]
            if mode == MODE_INSTALLATION:
                ok = t.data[1:] == PASSWORD
                if ok:
                    self.mode = mode
                return bytes([ACK]) + encode_reply(REPLY_MODE, bytes([0 if ok else 1]), address=self.address)
            bauds = {code: baud for baud, code in BAUD_MODES.items()}
            if mode in bauds:
                reply = bytes([ACK]) + encode_reply(REPLY_MODE, b"\x00", address=self.address)
                self.baud = bauds[mode]
                return reply
            if mode in (MODE_CONTINUOUS_ALL, MODE_REQUEST):
                self.mode = mode
                return bytes([ACK]) + encode_reply(REPLY_MODE, b"\x00", address=self.address)
            return bytes([ACK]) + encode_reply(REPLY_MODE, b"\x02", address=self.address)
        if t.command == CMD_VARIANT and len(t.data) == 4:
            angle, res = struct.unpack("<HH", t.data)
            ok = (angle, res) in ((100, 25), (100, 50), (100, 100), (180, 50), (180, 100))
            if ok:
                self.angle_deg, self.resolution_cdeg = angle, res
            data = bytes([1 if ok else 0]) + struct.pack("<HH", self.angle_deg, self.resolution_cdeg)
            return bytes([ACK]) + encode_reply(REPLY_VARIANT, data, address=self.address)
        return bytes([NAK])

    def scan_bytes(self, ranges: Sequence[int] | np.ndarray, flags=None) -> bytes:
        """A B0h measured-values telegram of ``ranges`` (in the LMS' unit) if streaming, else b""."""
        if self.mode != MODE_CONTINUOUS_ALL:
            return b""
        return encode_scan_reply(ranges, self.units, flags, address=self.address)
