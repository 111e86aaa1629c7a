"""SICK LMS 2xx: documented telegrams and CRC, streaming parser, start-up sequence, faults, reconnects."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
import serial

from deploy.drivers import sick_protocol as sp
from deploy.drivers.base import DriverConfigError
from deploy.drivers.sick import SickConf, SickLms


def crc_bytewise(data: bytes) -> int:
    """Oracle: the manual's CreateCRC written on two separate bytes, as some C ports do (no 16-bit ints)."""
    hi = lo = 0
    prev = 0
    for byte in data:
        carry = hi & 0x80
        hi = ((hi << 1) | (lo >> 7)) & 0xFF
        lo = (lo << 1) & 0xFF
        if carry:
            hi ^= 0x80
            lo ^= 0x05
        lo ^= byte
        hi ^= prev
        prev = byte
    return (hi << 8) | lo


# ---- documented telegrams -----------------------------------------------------------------------------
def test_start_continuous_output_request_is_the_documented_telegram():
    assert sp.request_mode(sp.MODE_CONTINUOUS_ALL) == bytes.fromhex("02 00 02 00 20 24 34 08")
    assert sp.crc16(bytes.fromhex("02 00 02 00 20 24")) == 0x0834  # sent low byte first: 34 08


@pytest.mark.parametrize(
    ("telegram", "built"),
    [
        # the usual LMS 2xx start-up telegrams as printed in the telegram listing's examples
        ("02 00 02 00 20 25 35 08", lambda: sp.request_mode(sp.MODE_REQUEST)),
        ("02 00 02 00 20 40 50 08", lambda: sp.request_baud(38400)),
        ("02 00 02 00 20 41 51 08", lambda: sp.request_baud(19200)),
        ("02 00 02 00 20 42 52 08", lambda: sp.request_baud(9600)),
        ("02 00 02 00 20 48 58 08", lambda: sp.request_baud(500000)),
        ("02 00 05 00 3B B4 00 64 00 97 49", lambda: sp.request_variant(180, 100)),
        ("02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5", lambda: sp.request_mode(sp.MODE_INSTALLATION)),
    ],
)
def test_configuration_telegrams_match_their_published_bytes(telegram, built):
    frame = bytes.fromhex(telegram)
    assert built() == frame
    assert sp.crc16(frame[:-2]) == frame[-2] | (frame[-1] << 8)


# Telegrams as written in a third-party field program for the LMS 291 (Olin College robotics blockset,
# LMS291_ChangeTo500KBaudRate.m, decimal byte lists): status request, 500 kbaud, installation mode with
# the password SICK_LMS, and "make the baud rate permanent" (66h 01h). Independent of our CRC code.
@pytest.mark.parametrize(
    ("decimal_bytes", "payload"),
    [
        ([2, 0, 1, 0, 49, 21, 18], bytes([0x31])),
        ([2, 0, 2, 0, 32, 72, 88, 8], bytes([0x20, 0x48])),
        ([2, 0, 10, 0, 32, 0, 83, 73, 67, 75, 95, 76, 77, 83, 190, 197], bytes([0x20, 0x00]) + b"SICK_LMS"),
        ([2, 0, 2, 0, 102, 1, 157, 78], bytes([0x66, 0x01])),
    ],
)
def test_telegrams_from_a_field_program_match(decimal_bytes, payload):
    assert sp.encode_telegram(0, payload) == bytes(decimal_bytes)


def test_crc_matches_an_independent_bytewise_form_of_the_routine():
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 17, 370, 812):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert sp.crc16(data) == crc_bytewise(data)


def test_ack_nak_bytes_and_a_documented_style_scan_reply_parse():
    # B0h reply to the host (ADR 80h), mm units (bits 14-15 = 01), 3 values, status 10h; built by hand
    body = bytes([0x02, 0x80, 0x0A, 0x00, 0xB0, 0x03, 0x40, 0xE8, 0x03, 0xD0, 0x07, 0xFE, 0x1F, 0x10])
    frame = body + struct.pack("<H", sp.crc16(body))
    p = sp.TelegramParser()
    items = p.feed(bytes([sp.ACK]) + frame + bytes([sp.NAK]))
    assert items[0] == sp.Handshake(True) and items[2] == sp.Handshake(False)
    t = items[1]
    assert (t.address, t.command, t.status) == (0x80, 0xB0, 0x10)
    values = sp.decode_scan(t, max_range_m=8.0)
    assert values.units == sp.UNITS_MM
    np.testing.assert_array_equal(values.raw, [1000, 2000, 8190])
    np.testing.assert_allclose(values.ranges_m, [1.0, 2.0, np.nan])  # 8190 = dazzle code -> unknown
    np.testing.assert_array_equal(values.no_return, [False, False, True])
    assert p.stats.telegrams == 1 and p.stats.rejected == 0


def test_cm_units_flags_and_error_codes():
    raw = [250, 0, 8183, 1200, 300]
    flags = [0, 0, 0, sp.FLAG_DAZZLE, sp.FLAG_FIELD_A | sp.FLAG_FIELD_B]
    frame = sp.encode_scan_reply(raw, units=sp.UNITS_CM, flags=flags)
    (t,) = sp.TelegramParser().feed(frame)
    v = sp.decode_scan(t, max_range_m=10.0)
    np.testing.assert_allclose(v.ranges_m, [2.5, np.nan, np.nan, np.nan, 3.0])  # zero, error code, dazzle
    np.testing.assert_array_equal(v.flags, flags)
    count_word = frame[5] | (frame[6] << 8)
    assert count_word == 5  # cm: bits 14-15 = 00


def test_parser_resynchronises_and_counts_bad_crc_for_any_chunking():
    rng = np.random.default_rng(11)
    good = [sp.encode_scan_reply(rng.integers(0, 8000, 181)) for _ in range(3)]
    corrupt = bytearray(good[1])
    corrupt[100] ^= 0x01
    junk = bytes([0x02, 0x80, 0xFF, 0x7F]) + b"\x13\x37\x02\x02"  # a false STX with an impossible length
    stream = junk + good[0] + bytes(corrupt) + b"\x00\x02\x80" + good[2]
    for trial in range(30):
        p = sp.TelegramParser()
        items = []
        cuts = np.sort(rng.choice(np.arange(1, len(stream)), size=trial, replace=False))
        for chunk in np.split(np.frombuffer(stream, dtype=np.uint8), cuts):
            items += p.feed(chunk.tobytes())
        telegrams = [i for i in items if isinstance(i, sp.Telegram)]
        assert [sp.encode_reply(t.command, t.data, t.status) for t in telegrams] == [good[0], good[2]]
        assert p.stats.crc_errors >= 1


def test_parser_never_raises_on_random_bytes():
    rng = np.random.default_rng(5)
    p = sp.TelegramParser()
    for _ in range(300):
        p.feed(rng.integers(0, 256, int(rng.integers(1, 400)), dtype=np.uint8).tobytes())
    frame = sp.encode_scan_reply(np.full(181, 1234))
    items = p.feed(b"\x00" * 900 + frame)  # flush any half-header left by the noise
    assert isinstance(items[-1], sp.Telegram) and items[-1].command == sp.REPLY_VALUES


def test_16_m_mode_values_keep_bits_13_and_14_as_range_bits():
    t = sp.Telegram(0x80, sp.REPLY_VALUES, struct.pack("<HHH", 2 | (sp.UNITS_MM << 14), 12000, 0x3FFF))
    v = sp.decode_scan(t, max_range_m=16.0, measuring_mode=0x04)
    np.testing.assert_allclose(v.ranges_m, [12.0, np.nan])  # 12 m, not 12000 & 1FFFh = 3.8 m
    wrapped = sp.decode_scan(t, max_range_m=16.0, measuring_mode=0x00)
    assert wrapped.ranges_m[0] == pytest.approx((12000 & 0x1FFF) / 1000)  # what an 8 m decoder would say


@pytest.mark.parametrize(
    ("status", "severity", "words"),
    [
        (0x00, 0, "no error"),
        (0x01, 1, "info"),
        (0x02, 2, "warning"),
        (0x03, 3, "error"),
        (0x04, 4, "fatal error"),
        (0x80, 3, "front window polluted"),
        (0x20, 2, "restart flag"),
    ],
)
def test_status_byte_severity(status, severity, words):
    got = sp.status_problem(status)
    assert got[0] == severity and words in got[1]


# ---- driver against the LMS emulator --------------------------------------------------------------
class LmsLink:
    """A cable between the driver and an emulated LMS; bytes pass only when both use the same baud."""

    def __init__(self, lms_baud: int = 9600, **lms_kwargs) -> None:
        self.lms = sp.SickDeviceEmulator(baud=lms_baud, **lms_kwargs)
        self.rx = b""
        self.unplugged = False
        self.opens = 0
        self.port = None

    def opener(self, url, baudrate):
        if self.unplugged:
            raise serial.SerialException(f"could not open port {url}")
        self.opens += 1
        self.port = LinkPort(self, baudrate)
        return self.port

    def stream(self, ranges_mm) -> None:
        if self.port is not None and self.port.baudrate == self.lms.baud:
            self.rx += self.lms.scan_bytes(ranges_mm)


class LinkPort:
    def __init__(self, link: LmsLink, baudrate: int) -> None:
        self.link, self.baudrate = link, baudrate

    def read(self, size=1):
        if self.link.unplugged:
            raise serial.SerialException("device disconnected")
        data, self.link.rx = self.link.rx[:size], self.link.rx[size:]
        return data

    def write(self, data):
        if self.link.unplugged:
            raise serial.SerialException("write failed")
        if self.baudrate == self.link.lms.baud:
            self.link.rx += self.link.lms.feed(data)
        return len(data)

    def close(self):
        pass


def run(lms: SickLms, t0: float, t1: float, dt: float = 0.1, link: LmsLink | None = None, ranges=None):
    scans = []
    for k in range(round((t1 - t0) / dt) + 1):
        if link is not None and ranges is not None:
            link.stream(ranges)
        scans += lms.poll(t0 + k * dt)
    return scans


def configured(lms: SickLms, t0: float = 0.1, t1: float = 3.0) -> float:
    """Poll until the start-up is done; returns the time it was."""
    t = t0
    while t <= t1 + 1e-9:
        lms.poll(t)
        if lms.health(t).detail == "ok" or not lms._steps:
            return t
        t = round(t + 0.05, 6)
    raise AssertionError(f"not configured by {t1} s: {lms.health(t1).detail}")


def test_start_up_probes_switches_baud_reads_config_sets_variant_and_streams_181_beams():
    link = LmsLink(lms_baud=9600)
    lms = SickLms(SickConf(port="fake", baud=38400), opener=link.opener)
    lms.open(0.0)
    assert "configuring: probe" in lms.health(0.0).detail
    configured(lms)
    cmds = [(t.command, t.data[:1]) for t in link.lms.requests]
    # stop stream (25h) first, baud, read config, variant with the stream stopped, then continuous
    assert cmds == [(0x20, b"\x25"), (0x20, b"\x40"), (0x74, b""), (0x3B, b"\xb4"), (0x20, b"\x24")]
    assert link.port.baudrate == 38400 and link.lms.baud == 38400
    assert link.lms.mode == sp.MODE_CONTINUOUS_ALL and link.lms.config_writes == 0
    ranges_mm = np.arange(181) * 40 + 500
    ranges_mm[90] = 8191  # not valid
    ranges_mm[91] = 0  # no echo
    scans = run(lms, 1.0, 1.2, link=link, ranges=ranges_mm)
    assert len(scans) == 3
    s = scans[-1]
    assert s.angles_rad.size == 181 and s.angles_rad[0] == 0.0 and s.angles_rad[-1] == pytest.approx(math.pi)
    assert s.angles_rad[90] == pytest.approx(math.pi / 2)  # beam 90 straight ahead
    expected = ranges_mm / 1000.0
    expected[90] = expected[91] = np.nan  # unknown, never "free"
    np.testing.assert_allclose(s.ranges_m, expected)
    assert s.t_s == pytest.approx(1.2 - 372 * 10 / 38400)  # end of reception minus 97 ms on the wire
    h = lms.health(1.2)
    assert h.ok and h.errors == 0


def test_a_streaming_lms_left_at_the_session_baud_is_found_by_the_probe():
    link = LmsLink(lms_baud=38400, power_up_mode=sp.MODE_CONTINUOUS_ALL)
    lms = SickLms(SickConf(port="fake", baud=38400), opener=link.opener)
    lms.open(0.0)
    assert link.lms.requests == []  # the 9600-baud probe never reached it
    link.stream(np.full(181, 3000))  # it streams meanwhile
    configured(lms)
    assert [t.data[:1] for t in link.lms.requests][:1] == [b"\x25"]  # the 38400 probe stopped the stream
    assert 0x40 not in [t.data[0] for t in link.lms.requests if t.command == 0x20]  # no baud change needed
    assert link.lms.mode == sp.MODE_CONTINUOUS_ALL and lms.config_failures == 1 and lms.lms_baud == 38400


def test_the_probe_tries_all_four_rates_then_backs_off():
    link = LmsLink(lms_baud=500000)
    lms = SickLms(SickConf(port="fake", baud=38400), opener=link.opener)
    lms.open(0.0)
    tried = []
    real = link.port.write
    link.port.write = lambda data: tried.append(link.port.baudrate) or real(data)
    configured(lms, 0.1, 20.0)
    assert tried[:3] == [38400, 19200, 500000]  # 9600 (power-up) already tried at open, no answer
    assert lms.lms_baud == 500000 and link.lms.baud == 38400


def test_an_lms_that_never_answers_is_retried_with_growing_delays():
    link = LmsLink(lms_baud=9600)
    link.lms._answer = lambda t: b""  # deaf
    lms = SickLms(SickConf(port="fake", baud=38400), opener=link.opener)
    lms.open(0.0)
    sends = []
    real = link.port.write
    link.port.write = lambda data: sends.append((lms_time[0], link.port.baudrate)) or real(data)
    lms_time = [0.0]
    for k in range(1, 400):
        lms_time[0] = k * 0.1
        lms.poll(lms_time[0])
    rounds = [t for (t, baud) in dict.fromkeys(sends) if baud == 9600]  # each round starts at the power-up rate
    gaps = np.diff(rounds)
    assert len(gaps) >= 4 and np.all(np.diff(gaps) >= -1e-9) and gaps[-1] > gaps[0]  # growing: backoff
    assert not lms.health(40.0).ok and "configuring: probe" in lms.health(40.0).detail


def test_a_16_m_mode_scanner_is_refused_when_writing_is_off():
    link = LmsLink(lms_baud=9600, measuring_mode=0x04)
    lms = SickLms(SickConf(port="fake", baud=38400, write_config=False), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    run(lms, 1.0, 3.0)
    h = lms.health(3.0)
    assert not h.ok and "16 m" in h.detail and "refused" in h.detail
    assert link.lms.mode != sp.MODE_CONTINUOUS_ALL and link.lms.config_writes == 0


def test_a_16_m_mode_scanner_is_rewritten_to_8_m_mode_in_installation_mode():
    link = LmsLink(lms_baud=9600, measuring_mode=0x04, strict=True)
    lms = SickLms(SickConf(port="fake", baud=38400), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    cmds = [(t.command, t.data[:1]) for t in link.lms.requests]
    assert cmds[3:6] == [(0x20, b"\x00"), (0x77, b"\x00"), (0x20, b"\x25")]  # install, write, leave
    assert link.lms.measuring_mode == 0x00 and link.lms.config_writes == 1 and link.lms.refused == []
    assert len(run(lms, 1.0, 1.2, link=link, ranges=np.full(181, 2000))) == 3


def test_92h_refusal_is_recognised_at_once_not_waited_out():
    link = LmsLink(lms_baud=9600, strict=True)
    lms = SickLms(SickConf(port="fake", baud=9600, reply_timeout_s=5.0), opener=link.opener)
    lms.open(0.0)
    real_answer = link.lms._answer
    calls = {"n": 0}

    def refuse_first_variant(t):
        if t.command == sp.CMD_VARIANT and calls["n"] == 0:
            calls["n"] += 1
            return link.lms._refuse(t)
        return real_answer(t)

    link.lms._answer = refuse_first_variant
    t = configured(lms)
    assert lms.refusals == 1 and t < 1.0  # retried after 0.25 s, not after the 5 s timeout


@pytest.mark.parametrize(
    ("status", "ok", "words"),
    [(0x02, True, "warning"), (0x03, False, "error"), (0x04, False, "fatal"), (0x80, False, "polluted")],
)
def test_status_byte_warning_reported_error_fatal_and_pollution_stop(status, ok, words):
    link = LmsLink(lms_baud=9600)
    lms = SickLms(SickConf(port="fake", baud=9600), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    run(lms, 1.0, 1.1, link=link, ranges=np.full(181, 2000))
    assert lms.health(1.1).ok
    link.lms.status = status
    run(lms, 1.2, 1.4, link=link, ranges=np.full(181, 2000))
    h = lms.health(1.4)
    assert h.ok is ok and words in h.detail
    link.lms.status = 0x00
    run(lms, 1.5, 1.6, link=link, ranges=np.full(181, 2000))
    assert lms.health(1.6).ok and lms.health(1.6).detail == "ok"


def test_scan_in_other_units_than_configured_is_rejected():
    link = LmsLink(lms_baud=9600)
    lms = SickLms(SickConf(port="fake", baud=9600), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    link.lms.config_block[sp.CONFIG_UNITS_BYTE] = sp.UNITS_CM  # changed behind the driver's back
    assert run(lms, 1.0, 1.2, link=link, ranges=np.full(181, 200)) == []
    h = lms.health(1.2)
    assert not h.ok and "cm" in h.detail and lms.bad_scans == 3


def test_power_on_telegram_restarts_the_configuration():
    link = LmsLink(lms_baud=9600, strict=True, power_up_mode=sp.MODE_CONTINUOUS_ALL)
    lms = SickLms(SickConf(port="fake", baud=9600), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    link.rx += link.lms.power_on(1.0)
    link.lms.mode = sp.MODE_REQUEST  # e.g. a power-up configured for values on request
    lms.poll(1.0)
    assert lms.restarts == 1 and not lms.health(1.0).ok
    configured(lms, 1.1)
    assert link.lms.mode == sp.MODE_CONTINUOUS_ALL
    assert len(run(lms, 1.6, 1.7, link=link, ranges=np.full(181, 2000))) == 2 and lms.health(1.7).ok


def test_a_silent_configured_lms_is_probed_again():
    link = LmsLink(lms_baud=9600)
    lms = SickLms(SickConf(port="fake", baud=38400, restart_after_s=2.0), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    run(lms, 1.0, 1.1, link=link, ranges=np.full(181, 2000))
    link.lms = sp.SickDeviceEmulator(baud=9600)  # power-cycled behind a working cable: 9600, silent
    run(lms, 1.2, 3.5)
    assert lms.restarts == 1
    configured(lms, 3.5, 8.0)
    assert link.lms.baud == 38400 and link.lms.mode == sp.MODE_CONTINUOUS_ALL


def test_requests_are_paced_byte_by_byte_above_38400_baud():
    link = LmsLink(lms_baud=500000)
    writes = []
    real_write = link.opener
    link.opener = None
    lms = SickLms(
        SickConf(port="fake", baud=500000, power_up_baud=500000, set_variant=False),
        opener=lambda url, baud: _recording(real_write(url, baud), writes),
    )
    lms.open(0.0)
    configured(lms)
    expected = sp.request_mode(sp.MODE_REQUEST) + sp.request_config() + sp.request_mode(sp.MODE_CONTINUOUS_ALL)
    assert writes == [bytes([b]) for b in expected]
    assert link.lms.mode == sp.MODE_CONTINUOUS_ALL


def _recording(port, writes):
    real = port.write
    port.write = lambda data: writes.append(data) or real(data)
    return port


def test_wrong_beam_count_is_rejected_and_counted():
    link = LmsLink()
    lms = SickLms(SickConf(port="fake", baud=9600), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    assert run(lms, 0.4, 0.4, link=link, ranges=np.full(361, 1000)) == []
    assert lms.bad_scans == 1 and lms.errors == 1


def test_bad_crc_and_garbage_between_scans_are_skipped_and_counted():
    link = LmsLink()
    lms = SickLms(SickConf(port="fake", baud=9600), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    good = link.lms.scan_bytes(np.full(181, 2000))
    bad = bytearray(good)
    bad[-3] ^= 0xFF
    link.rx += b"\xaa\x55" + bytes(bad) + b"\x02\x02" + good
    scans = lms.poll(0.4)
    assert len(scans) == 1 and np.allclose(scans[0].ranges_m, 2.0)
    assert lms.parser.stats.crc_errors == 1 and lms.errors >= 1


def test_pulled_cable_reconnects_reconfigures_and_health_recovers():
    link = LmsLink()
    lms = SickLms(SickConf(port="fake", baud=38400), opener=link.opener)
    lms.open(0.0)
    configured(lms)
    run(lms, 1.0, 1.2, link=link, ranges=np.full(181, 1500))
    assert lms.health(1.2).ok
    link.unplugged = True
    link.lms = sp.SickDeviceEmulator(baud=9600)  # the LMS lost power too: back at 9600, request mode
    assert lms.poll(1.3) == []
    assert not lms.health(1.3).ok and lms.health(1.3).errors == 1
    link.unplugged = False
    # reopen at 1.8 s; the session rate probed first (1 s, no answer: it lost power), then 9600
    scans = run(lms, 1.4, 4.0, link=link, ranges=np.full(181, 1500))
    assert link.opens == 2 and link.lms.baud == 38400 and link.lms.mode == sp.MODE_CONTINUOUS_ALL
    assert scans and lms.health(4.0).ok and lms.health(4.0).reconnects == 1


def test_silent_laser_is_unhealthy_after_its_timeout():
    link = LmsLink()
    lms = SickLms(SickConf(port="fake", baud=9600, rx_timeout_s=0.5), opener=link.opener)
    lms.open(0.0)
    t = configured(lms)
    run(lms, t, t + 0.2, link=link, ranges=np.full(181, 1500))
    assert lms.health(t + 0.7).ok
    h = lms.health(t + 0.8)
    assert not h.ok and "silent" in h.detail


def test_over_pyserial_loop_url_scans_decode_but_health_says_not_configured():
    ports = {}

    def opener(url, baud):
        ports["p"] = serial.serial_for_url(url, baudrate=baud, timeout=0)
        return ports["p"]

    lms = SickLms(SickConf(port="loop://", baud=9600), opener=opener)
    lms.open(0.0)
    ports["p"].write(sp.encode_scan_reply(np.full(181, 4000)))
    scans = lms.poll(0.1)  # our own request comes back too (ADR 00h): skipped as garbage
    assert len(scans) == 1 and np.allclose(scans[0].ranges_m, 4.0)
    h = lms.health(0.1)
    assert not h.ok and "configuring" in h.detail


@pytest.mark.parametrize(
    "kwargs",
    [{"baud": 115200}, {"scan_angle_deg": 270}, {"resolution_deg": 0.25}, {"address": 0x80}, {"power_up_baud": 4800}],
)
def test_config_mistakes_raise(kwargs):
    with pytest.raises(DriverConfigError):
        SickConf(**kwargs)
