"""The virtual chair's ptys speak the three device protocols: the real drivers (pyserial on the pty paths,
lock-step clock) read back exactly what the simulator produced (the env's own frame is the oracle)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import serial

from classic.errors import ConfigError
from classic.gps.nmea import nmea_sentence
from deploy.config import load_chair_config
from deploy.drivers.gps import GarminGps
from deploy.drivers.roboteq import AxisCal, RoboteqConf, RoboteqDrive, wheel_commands
from deploy.drivers.sick import SickLms
from deploy.virtual.chair import JOYSTICK_NOISE_MV, LockstepClock, VirtualChair, scan_mm
from deploy.virtual.devices import GpsDeviceEmulator, split_sentences, stick_to_mv, wheel_counts
from deploy.virtual.faults import FaultConf, parse_faults


@pytest.fixture
def chair(tmp_path):
    c = VirtualChair(tmp_path, "thesis-square", seed=3, stick_hold_s=0.0)
    yield c
    c.close()


def rig(chair):
    clock = LockstepClock(chair)
    opener = chair.lockstep_opener()
    devs = {
        "gps": GarminGps(chair.gps_conf, opener),
        "laser": SickLms(chair.laser_conf, opener),
        "drive": RoboteqDrive(chair.drive_conf, opener),
    }
    for d in devs.values():
        assert d.open(clock.now())
    return clock, devs


def poll_all(devs, clock, out):
    for name, d in devs.items():
        out.setdefault(name, []).extend(d.poll(clock.now()))


def test_ports_are_ptys_and_chair_yaml_points_at_them(chair):
    path = chair.write_config()
    conf = load_chair_config(path)
    for name, port in (
        ("gps", conf.devices.gps.port),
        ("laser", conf.devices.laser.port),
        ("drive", conf.devices.drive.port),
    ):
        assert port == str(chair.links[name].path)
        assert os.path.realpath(port).startswith("/dev/pts/")
    assert conf.devices.drive.track_m == chair.env.chair.track_m
    assert conf.controller.classical.mode == "autonomous"
    x, y = load_chair_config(path).route.start.lat_deg, load_chair_config(path).route.start.lon_deg
    sx, sy = chair.env.route.frame.to_local(x, y)
    assert math.hypot(sx - chair.env.start_pose.x_m, sy - chair.env.start_pose.y_m) < 1e-6


def test_gps_emulator_pgrmo_pgrmc_like_the_gps18():
    emu = GpsDeviceEmulator()
    pgrmc = nmea_sentence("PGRMC,3,,,,,,,,A,,,,,").encode()
    current = nmea_sentence("PGRMC,3,,100,,,,,,A,5,1,1,4,30").encode()
    assert emu.feed(pgrmc) == current and emu.nv_writes == 1  # answered with the whole current configuration
    erroneous = nmea_sentence("PGRMC,X,,,,,,,,A,,,,,").encode()
    assert emu.feed(erroneous) == current and emu.nv_writes == 1  # refused: the values unchanged come back
    assert emu.feed(nmea_sentence("PGRMCE").encode()) == current
    emu.rejected = 0
    bad = bytearray(nmea_sentence("PGRMO,,2").encode())
    bad[-4] ^= 1  # checksum digit wrong: ignored
    assert emu.feed(bytes(bad)) == b"" and emu.rejected == 1 and len(emu.enabled) == 5
    emu.feed("".join(nmea_sentence(b) for b in ("PGRMO,,2", "PGRMO,GPGGA,1", "PGRMO,PGRME,1")).encode())
    epoch = b"".join(nmea_sentence(b).encode() for b in ("GPGGA,1,2", "GPRMC,1", "GPVTG,1", "PGRME,1,M"))
    assert [s[:6] for s in emu.output(epoch)] == [b"$GPGGA", b"$PGRME"]


def test_nmea_over_the_pty_at_5_hz_is_the_gps_models_bytes(chair):
    clock = LockstepClock(chair)
    port = serial.serial_for_url(str(chair.links["gps"].path), 19200, timeout=0)
    try:
        got = b""
        for _ in range(10):
            clock.sleep(0.1)
            got += port.read(65536)
        sent = split_sentences(got)
        ggas = [s for s in sent if s.startswith(b"$GPGGA")]
        assert len(ggas) == 5  # 1 s at 5 Hz
        times = [float(s.split(b",")[1]) for s in ggas]
        assert np.allclose(np.diff(times), 0.2)
        fix = chair.env.frame.gps
        assert got.endswith(chair.env.gps.nmea(fix))  # the last epoch, byte for byte
    finally:
        port.close()


def test_drivers_read_back_the_simulated_sensors(chair):
    chair.person.notice_s = math.inf  # the motors stay at zero here: the user must not let go
    clock, devs = rig(chair)
    out: dict = {}
    for _ in range(30):
        poll_all(devs, clock, out)
        devs["drive"].drive(0.0, 0.0, clock.now())
        clock.sleep(0.1)
    poll_all(devs, clock, out)
    now = clock.now()
    assert all(d.health(now).ok for d in devs.values()), {n: d.health(now) for n, d in devs.items()}
    frame = chair.env.frame
    # laser: the start-up sequence ran (baud, variant, continuous), the scan is the simulated one in mm
    assert chair.sick.baud == 38400 and chair.sick.mode == 0x24
    scan = out["laser"][-1]
    # stamped at the end of its reception less its 372 bytes at 38400 baud; no return = unknown (NaN)
    assert scan.t_s == pytest.approx(now - 372 * 10 / 38400) and scan.ranges_m.size == 181
    expect = np.where(frame.laser.ranges_m >= 8.0, np.nan, np.round(frame.laser.ranges_m * 1000) / 1000)
    np.testing.assert_allclose(scan.ranges_m, expect, atol=1e-12)
    # GPS: the decoded epoch is the model's fix (to the 5 minute-decimals of the NMEA: < 2 cm)
    fix = devs["gps"].latest(now)[0]
    sim = frame.gps
    assert sim is not None and sim.has_fix
    lat_m = (fix.lat_deg - sim.lat_deg) * 111_000
    lon_m = (fix.lon_deg - sim.lon_deg) * 111_000 * math.cos(math.radians(sim.lat_deg))
    assert abs(fix.utc_s - sim.utc_s) <= 0.2 + 1e-9 and math.hypot(lat_m, lon_m) < 0.3
    # joystick: the user's stick (mV, chair.yaml's calibration) back within one mV of quantisation and
    # five sigma of the ADC's noise (a noise-free held stick would read as stuck)
    joy = devs["drive"].latest_joystick
    c = chair.drive_conf
    tol = (1.0 + 5 * JOYSTICK_NOISE_MV) / c.joystick_forward.span_mv / (1 - c.joystick_deadband) + 1e-9
    assert joy.forward == pytest.approx(frame.joystick.forward, abs=tol)
    assert joy.turn == pytest.approx(frame.joystick.turn, abs=tol)
    assert abs(frame.joystick.forward) > 0.2  # the cooperative user pushes: not a trivial zero


def test_motor_commands_drive_the_chair_and_encoders_count_its_wheels(chair):
    clock, devs = rig(chair)
    out: dict = {}
    left0, right0 = chair.env.chair.wheel_angles_rad()
    for _ in range(40):
        poll_all(devs, clock, out)
        devs["drive"].drive(0.5, 0.2, clock.now())
        clock.sleep(0.1)
    poll_all(devs, clock, out)
    cl, cr = wheel_commands(chair.drive_conf, 0.5, 0.2)
    assert tuple(chair.roboteq.motor) == (cl, cr)
    vl, vr = chair.wheel_speeds()
    assert vl == pytest.approx(cl * 1.7 / 1000) and vr == pytest.approx(cr * 1.7 / 1000)
    info_v = chair.trace.v_m_s[-1]
    assert info_v == pytest.approx((vl + vr) / 2, abs=0.05)  # the physics follows the wheel speeds
    # the driver's tick count is the wheel angle in counts (the reply read this tick: last physics step's)
    odo = devs["drive"].latest_odometry
    left, right = chair.env.chair.wheel_angles_rad()
    cpr = chair.drive_conf.counts_per_rev
    diff_now = wheel_counts(right, cpr) - wheel_counts(left, cpr)
    diff_0 = wheel_counts(right0, cpr) - wheel_counts(left0, cpr)
    assert odo.right_ticks - odo.left_ticks == pytest.approx(diff_now - diff_0, abs=0.06 * cpr)
    assert odo.v_m_s == pytest.approx((vl + vr) / 2, abs=0.05)


def test_serial_watchdog_stops_the_motors_after_its_300_ms(chair):
    clock, devs = rig(chair)
    out: dict = {}
    for _ in range(20):
        poll_all(devs, clock, out)
        devs["drive"].drive(0.6, 0.0, clock.now())
        clock.sleep(0.1)
    assert chair.roboteq.watchdog_ms == RoboteqConf().watchdog_ms == 300 and chair.roboteq.motor != (0, 0)
    t_last = clock.now() - 0.1  # the last command was read by the chair at the previous step
    moving = []
    for _ in range(15):  # the PC falls silent
        clock.sleep(0.1)
        moving.append((clock.now(), chair.roboteq.motor != (0, 0)))
    stopped_at = next(t for t, m in moving if not m)
    assert 0.3 < stopped_at - t_last <= 0.4 + 1e-9
    assert abs(chair.trace.v_m_s[-1]) < 0.05  # and the chair has come to rest


def test_stick_mv_inverts_the_driver_calibration():
    cal = AxisCal(channel=1, centre_mv=2480.0, span_mv=1900.0, sign=-1)
    for x in np.linspace(-1, 1, 81):
        assert cal.value(stick_to_mv(x, cal, 0.05), 0.05) == pytest.approx(x, abs=1.0 / 1900 / 0.95 + 1e-12)
    assert stick_to_mv(0.0, cal, 0.05) == 2480


def test_scan_mm_encodes_no_return_as_the_lms_error_code():
    mm = scan_mm(np.array([0.0004, 1.2344, 7.9996, 8.0]), 8.0)
    assert mm.tolist() == [0, 1234, 8000, 0x1FF7]


def test_pulled_port_reconnects_the_driver_on_the_same_path(tmp_path):
    chair = VirtualChair(
        tmp_path,
        "thesis-square",
        seed=1,
        stick_hold_s=0.0,
        faults=[FaultConf("port_pulled", 1.0, 1.0, {"device": "laser"})],
    )
    try:
        clock, devs = rig(chair)
        out: dict = {}
        health = []
        for _ in range(60):
            poll_all(devs, clock, out)
            health.append((clock.now(), devs["laser"].health(clock.now()).ok))
            clock.sleep(0.1)
        lost = [t for t, ok in health if not ok and t > 1.0]
        assert lost and 1.0 <= lost[0] <= 1.1 + 1e-9
        assert devs["laser"].reconnects == 1 and health[-1][1]  # back after the backoff, configured again
        assert out["laser"][-1].t_s == pytest.approx(clock.now() - 0.1 - 372 * 10 / 38400)
    finally:
        chair.close()


def test_faults_file_is_validated():
    faults = parse_faults([{"kind": "gps_jump", "at_s": 3, "params": {"offset_m": 30}}])
    assert faults[0].params == {"offset_m": 30, "bearing_deg": 90.0} and faults[0].end_s == math.inf
    for bad in (
        [{"kind": "meteor", "at_s": 1}],
        [{"kind": "port_pulled", "at_s": 1, "params": {"device": "x"}}],
        [{"kind": "gps_jump", "at_s": -1}],
        [{"kind": "garbage", "at_s": 1, "params": {"bytes": 3}}],
        {"kind": "gps_jump"},
    ):
        with pytest.raises(ConfigError):
            parse_faults(bad)
