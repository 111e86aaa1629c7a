"""Garmin GPS 18 driver: PGRMO/PGRMC sentences as documented, NMEA decoding, faults, reconnects."""

from __future__ import annotations

import math

import pytest
import serial
from pynmeagps import SET, NMEAMessage, NMEAReader

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.gps.nmea import nmea_sentence
from deploy.drivers.base import DriverConfigError
from deploy.drivers.gps import GarminGps, GpsConf, output_config, pgrmc, pgrmo
from deploy.virtual.devices import GPS18_5HZ_SENTENCES, GPS_SENTENCES, GpsDeviceEmulator


class FakePort:
    """A serial port the test controls: bytes to read, bytes written, and a cable to pull."""

    def __init__(self, link: FakeLink, baudrate: int) -> None:
        self.link, self.baudrate = link, baudrate
        self.open = True

    def read(self, size: int = 1) -> bytes:
        if self.link.unplugged or not self.open:
            raise serial.SerialException("device reports readiness to read but returned no data")
        data, self.link.rx = self.link.rx[:size], self.link.rx[size:]
        return data

    def write(self, data: bytes) -> int:
        if self.link.unplugged:
            raise serial.SerialException("write failed: [Errno 5] Input/output error")
        self.link.tx += data
        return len(data)

    def close(self) -> None:
        self.open = False


class FakeLink:
    def __init__(self) -> None:
        self.rx = b""
        self.tx = b""
        self.unplugged = False
        self.opens = 0

    def opener(self, url: str, baudrate: int) -> FakePort:
        if self.unplugged:
            raise serial.SerialException(f"could not open port {url}: No such file or directory")
        self.opens += 1
        return FakePort(self, baudrate)


def epoch(hhmmss: str, lat: str = "4530.13860", lon: str = "07337.65060") -> bytes:
    """One Garmin 5 Hz epoch: GGA, RMC, GSA, PGRME (time with tenths, as the GPS 18-5Hz sends)."""
    return "".join(
        [
            nmea_sentence(f"GPGGA,{hhmmss},{lat},N,{lon},W,2,08,0.9,45.0,M,-32.0,M,,"),
            nmea_sentence(f"GPRMC,{hhmmss},A,{lat},N,{lon},W,001.0,090.0,120311,014.8,W,D"),
            nmea_sentence("GPGSA,A,3,04,05,09,12,,,,,,,,,1.8,0.9,1.5"),
            nmea_sentence("PGRME,2.1,M,3.4,M,4.0,M"),
        ]
    ).encode("ascii")


# ---- documented sentences ---------------------------------------------------------------------------
def test_pgrmo_disable_all_and_enable_one_match_garmin_syntax_and_pynmeagps():
    assert pgrmo("", 2) == "$PGRMO,,2*75\r\n"  # "disable all output sentences"
    assert pgrmo("GPGGA", 1) == "$PGRMO,GPGGA,1*20\r\n"
    for line in output_config():
        msg = NMEAReader.parse(line.encode(), msgmode=SET)  # validates the checksum
        ref = NMEAMessage("P", "GRMO", SET, msgId=msg.msgId, tgtmode=msg.tgtmode).serialize()
        assert ref == line.encode()


def test_output_config_selects_exactly_the_thesis_sentences():
    lines = output_config()
    assert lines[0] == "$PGRMO,,2*75\r\n"
    assert [ln.split(",")[1] for ln in lines[1:]] == ["GPGGA", "GPRMC", "GPVTG", "GPGSA", "PGRME"]
    assert all(ln.split(",")[2].startswith("1*") for ln in lines[1:])


def test_pgrmc_has_the_14_fields_of_the_tech_spec_with_nulls_for_no_change():
    line = pgrmc("A", "A", 19200)
    body = line[1 : line.index("*")]
    fields = body.split(",")[1:]
    assert len(fields) == 14
    assert fields[0] == "A" and fields[8] == "A" and fields[9] == "5"  # 5 = 19200 baud
    assert all(f == "" for i, f in enumerate(fields) if i not in (0, 8, 9))
    msg = NMEAReader.parse(line.encode(), msgmode=SET)  # independent checksum check
    assert (msg.fix, msg.diff, msg.baudRate) == ("A", "A", 5)
    assert pgrmc("3", None, 38400).split(",")[10] == "8"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"baud": 12345},
        {"sentences": ("GPGGA", "gprmc")},
        {"fix_mode": "X"},
        {"device_baud": 115200},
        {"rx_timeout_s": 0.0},
        {"port": ""},
    ],
)
def test_config_mistakes_raise_typed_errors(kwargs):
    with pytest.raises(DriverConfigError):
        GpsConf(**kwargs)


def test_conf_from_mapping_rejects_unknown_keys():
    conf = from_mapping(GpsConf, {"port": "loop://", "baud": 4800, "backoff": {"min_s": 1.0}})
    assert conf.baud == 4800 and conf.backoff.min_s == 1.0
    with pytest.raises(ConfigError):
        from_mapping(GpsConf, {"bauds": 4800})


# ---- decoding, faults ---------------------------------------------------------------------------------
def test_open_sends_config_then_decodes_epochs_into_fixes():
    link = FakeLink()
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    assert gps.open(0.0)
    assert link.tx.decode() == "".join(gps.config_sentences())
    link.rx = epoch("123519.00") + epoch("123519.20")
    fixes = gps.poll(0.1)
    assert len(fixes) == 1  # the second epoch is closed by the next one
    fix = fixes[0]
    assert fix.lat_deg == pytest.approx(45 + 30.1386 / 60, abs=1e-9)
    assert fix.lon_deg == pytest.approx(-(73 + 37.6506 / 60), abs=1e-9)
    assert (fix.quality, fix.num_sats, fix.hdop, fix.hpe_m, fix.epe_m) == (2, 8, 0.9, 2.1, 4.0)
    assert fix.speed_m_s == pytest.approx(1852 / 3600, rel=1e-9)
    latest, age = gps.latest(0.3)
    assert latest == fix and age == pytest.approx(0.2)
    assert gps.health(0.2).ok and gps.errors == 0


def test_garbage_and_bad_checksums_are_skipped_and_counted():
    link = FakeLink()
    gps = GarminGps(GpsConf(port="fake", configure=False), opener=link.opener)
    gps.open(0.0)
    good = epoch("123519.00")
    bad = nmea_sentence("GPGGA,123519.20,4530.13860,N,07337.65060,W,2,08,0.9,45.0,M,-32.0,M,,")
    bad = bad.replace("*", "*0").replace("*0", "*", 1)[:-4] + "00\r\n"  # wrong checksum digits
    link.rx = b"\x00\xff garbage\r\n" + good + bad.encode() + b"$GPG\x01\x02\r\n" + epoch("123519.40")
    fixes = gps.poll(0.1) + gps.reader.flush()
    assert [f.utc_s for f in fixes] == [
        pytest.approx(12 * 3600 + 35 * 60 + 19.0),
        pytest.approx(12 * 3600 + 35 * 60 + 19.4),
    ]
    assert gps.rejected["checksum"] == 1
    assert gps.errors == 3 == sum(gps.rejected.values())


def test_silent_receiver_becomes_unhealthy_after_its_timeout():
    link = FakeLink()
    gps = GarminGps(GpsConf(port="fake", rx_timeout_s=1.0), opener=link.opener)
    gps.open(0.0)
    assert not gps.health(0.0).ok  # open, nothing received yet
    link.rx = epoch("000000.00")
    gps.poll(0.5)
    assert gps.health(1.4).ok
    h = gps.health(1.6)
    assert not h.ok and "silent" in h.detail and h.last_rx_s == 0.5


def test_pulled_and_restored_port_reconnects_with_backoff_and_recovers():
    link = FakeLink()
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    gps.open(0.0)
    link.rx = epoch("000000.00")
    gps.poll(0.1)
    link.unplugged = True
    assert gps.poll(0.2) == []  # read raises inside: no exception out of poll
    h = gps.health(0.2)
    assert not h.ok and "read failed" in h.detail and h.errors == 1
    gps.poll(0.5)  # retry due at 0.2 + 0.5 s: not yet
    gps.poll(0.8)  # tries, the port is still missing -> next retry 1.0 s later
    assert link.opens == 1 and not gps.is_open
    link.unplugged = False
    gps.poll(1.5)
    assert link.opens == 1  # still backing off (retry at 1.8)
    link.tx = b""
    gps.poll(1.9)
    assert link.opens == 2 and gps.is_open
    assert link.tx.decode().startswith("$PGRMO") and "$PGRMCE" in link.tx.decode()  # reconfigured on reopen
    link.rx = epoch("000001.00") + epoch("000001.20")
    assert len(gps.poll(2.0)) == 1
    h = gps.health(2.0)
    assert h.ok and h.reconnects == 1 and h.errors == 1


def test_never_raises_on_random_bytes():
    import numpy as np

    rng = np.random.default_rng(7)
    link = FakeLink()
    gps = GarminGps(GpsConf(port="fake", configure=False), opener=link.opener)
    gps.open(0.0)
    for k in range(200):
        link.rx = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
        gps.poll(0.01 * k)
    link.rx = epoch("000002.00") + epoch("000002.20")
    assert gps.poll(3.0)[0].has_fix


def test_over_pyserial_loop_url():
    ports = {}

    def opener(url, baud):
        ports["p"] = serial.serial_for_url(url, baudrate=baud, timeout=0)
        return ports["p"]

    gps = GarminGps(GpsConf(port="loop://"), opener=opener)
    assert gps.open(0.0)
    assert gps.poll(0.05) == []  # loop:// hands our own PGRMO/PGRMCE back: valid, ignored sentences
    assert not gps.config_echoed and gps.config_state == "reading back"
    assert gps.rejected["unknown"] == 1 and gps.errors == 1  # our $PGRMCE: not a sentence a receiver sends
    ports["p"].write(epoch("101010.00") + epoch("101010.20"))
    fixes = gps.poll(0.1)
    assert len(fixes) == 1 and math.isclose(fixes[0].utc_s, 36610.0)
    gps.close()
    assert not gps.is_open and not gps.health(0.2).ok


# ---- PGRMC read back, written only when it differs; PGRME optional ------------------------------------
class EmulatedLink(FakeLink):
    """A FakeLink whose receiver side is the virtual chair's GPS 18 emulator."""

    def __init__(self, sentences=GPS_SENTENCES) -> None:
        super().__init__()
        self.gps = GpsDeviceEmulator(sentences)

    def opener(self, url: str, baudrate: int) -> FakePort:
        port = super().opener(url, baudrate)
        real = port.write
        port.write = lambda data: (real(data), self._answer(data))[0]
        return port

    def _answer(self, data: bytes) -> int:
        self.rx += self.gps.feed(data)
        return len(data)


def test_pgrmc_already_as_wanted_is_verified_and_not_written():
    link = EmulatedLink()
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    gps.open(0.0)
    gps.poll(0.1)
    assert gps.config_state == "verified" and gps.pgrmc_writes == 0 and link.gps.nv_writes == 0
    assert "$PGRMC," not in link.tx.decode()  # only PGRMO and $PGRMCE were sent


def test_pgrmc_that_differs_is_written_once_and_verified_by_reading_it_back():
    link = EmulatedLink()
    link.gps.pgrmc[0] = "3"  # 3D only
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    gps.open(0.0)
    gps.poll(0.1)
    gps.poll(0.2)
    assert gps.config_state == "verified" and gps.pgrmc_writes == 1 and link.gps.nv_writes == 1
    assert link.gps.pgrmc[0] == "A"
    gps.close()
    gps.open(1.0)  # a second open does not write the non-volatile memory again
    gps.poll(1.1)
    assert link.gps.nv_writes == 1 and gps.config_state == "verified"


def test_an_echoed_but_refused_pgrmc_is_a_mismatch_not_accepted():
    link = EmulatedLink()
    link.gps.pgrmc[0] = "3"
    link.gps._set_pgrmc = lambda args: False  # the receiver refuses, answering its unchanged values
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    gps.open(0.0)
    gps.poll(0.1)
    gps.poll(0.2)
    assert gps.config_echoed and gps.config_state.startswith("mismatch") and "fix mode 3" in gps.config_state


def test_no_answer_to_pgrmce_is_said():
    link = FakeLink()
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    gps.open(0.0)
    for k in range(1, 80):
        gps.poll(0.1 * k)
    assert gps.config_state == "no answer to $PGRMCE" and link.tx.decode().count("$PGRMCE") == 3


def test_a_gps18_5hz_without_pgrme_gives_hdop_fixes_and_says_so_once(caplog):
    link = EmulatedLink(GPS18_5HZ_SENTENCES)
    gps = GarminGps(GpsConf(port="fake"), opener=link.opener)
    gps.open(0.0)
    fixes = []
    for k in range(1, 30):
        no_pgrme = b"".join(s for s in link.gps.output(epoch(f"1200{k // 5:02d}.{(k % 5) * 2}0")))
        link.rx += no_pgrme
        fixes += gps.poll(0.2 * k)
    assert fixes and all(f.hpe_m is None and f.hdop == 0.9 for f in fixes)
    said = [r for r in caplog.records if "PGRME" in r.getMessage()]
    assert len(said) == 1 and "HDOP" in said[0].getMessage() and gps.health(0.2 * 29).ok
