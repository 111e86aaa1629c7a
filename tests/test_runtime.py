"""deploy.runtime on a fake chair in simulated time: the real drivers (GarminGps, SickLms, RoboteqDrive)
talk to the protocol emulators through in-memory ports; a unicycle integrates the RoboteQ's applied wheel
commands. Each fail-safe reaction is measured in loop-clock time and chair distance."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.gps.geo import EnuFrame
from classic.gps.nmea import nmea_sentence
from classic.navigation.gpx import load_gpx
from classic.perception.scanner import ScannerGeometry
from classic.types import Estimate, Pose2D
from deploy.config import ChairConfig, ControllerChoice, DevicesConf, RouteConf, release_stop_distance_m
from deploy.drivers.gps import GarminGps, GpsConf
from deploy.drivers.roboteq import RoboteqConf, RoboteqDrive
from deploy.drivers.roboteq_protocol import RoboteqDeviceEmulator
from deploy.drivers.sick import SickConf, SickLms
from deploy.drivers.sick_protocol import SickDeviceEmulator
from deploy.limiter import braking_distance_m
from deploy.log import read_log
from deploy.runtime import Devices, Runtime, SimClock, make_controller, merge_odometry

GPX = "wheelnav/data/thesis_square.gpx"
ROUTE = load_gpx(GPX)
GEOM = ScannerGeometry()
FLAT_MM = np.round(np.minimum(GEOM.expected_range_flat(GEOM.angles_rad), GEOM.max_range_m) * 1000).astype(int)


class Port:
    """An in-memory serial port: writes go to ``on_write``, reads drain ``rx``."""

    def __init__(self, world, on_write):
        self.world, self.on_write, self.rx, self.baudrate = world, on_write, bytearray(), 0

    def read(self, size=1):
        self.world.advance_to(self.world.clock.now())
        if self.world.cut.get(self.name):
            return b""
        out = bytes(self.rx[:size])
        del self.rx[:size]
        return out

    def write(self, data):
        if not self.world.cut.get(self.name):
            self.rx += self.on_write(bytes(data))
        return len(data)

    def close(self):
        pass


class FakeChair:
    """The world: chair kinematics, sensors emitting on schedule, fault switches."""

    def __init__(self, clock, start: Pose2D, gps_period=0.2, scan_period=0.1):
        self.clock = clock
        self.x, self.y, self.th = start.x_m, start.y_m, start.theta_rad
        self.t = clock.now()
        self.odo_m = 0.0
        self.stick = (0.0, 0.0)
        self.cut: dict[str, bool] = {}
        self.gps_jump_m = 0.0
        self.frame = EnuFrame(ROUTE.lat_deg[0], ROUTE.lon_deg[0])
        self.roboteq = RoboteqDeviceEmulator(analog_noise_mv=2.0, rng=np.random.default_rng(7))  # a real pot flickers
        self.sick = SickDeviceEmulator()
        self.conf = RoboteqConf(port="fake://roboteq")
        self.ports: dict[str, Port] = {}
        self._next_gps = self.t + 0.05
        self._next_scan = self.t + 0.03
        self.gps_period, self.scan_period = gps_period, scan_period
        self.counts = [0.0, 0.0]
        self.trace: list[tuple[float, float, float]] = []  # (t, v, distance)
        self.rng = np.random.default_rng(11)  # an LMS' range noise (σ ~ 5 mm): no two scans identical
        self.frozen = False  # repeat the last scan (a frozen laser)
        self._scan = FLAT_MM

    def opener(self, url, baud):
        name = url.split("://")[1]
        if self.cut.get(name + "_open"):
            raise OSError("no such device")
        feed = {
            "gps": lambda b: b"",
            "sick": self.sick.feed,
            "roboteq": lambda b: self.roboteq.feed(b, self.clock.now()),
        }[name]
        port = Port(self, feed)
        port.name = name
        self.ports[name] = port
        return port

    def wheel_speeds(self):
        left, right = self.roboteq.motor
        s = self.conf.max_wheel_speed_m_s / 1000.0
        return left * s, right * s

    def advance_to(self, now):
        while self.t < now - 1e-12:
            h = min(0.005, now - self.t)
            self.roboteq.tick(self.t)
            vl, vr = self.wheel_speeds()
            v, w = (vl + vr) / 2.0, (vr - vl) / self.conf.track_m
            mid = self.th + 0.5 * w * h
            self.x += v * h * math.cos(mid)
            self.y += v * h * math.sin(mid)
            self.th += w * h
            self.odo_m += abs(v) * h
            self.counts[0] += vl * h / self.conf.metres_per_count
            self.counts[1] += vr * h / self.conf.metres_per_count
            self.t += h
            self.trace.append((self.t, v, self.odo_m))
            self._emit()
        self.roboteq.tick(now)
        self.roboteq.set_counts(int(self.counts[0]), int(self.counts[1]))
        f, t = self.stick
        self.roboteq.analog_mv[0] = round(2500 + 2000 * f)
        self.roboteq.analog_mv[1] = round(2500 + 2000 * t)

    def _emit(self):
        if self.t >= self._next_gps:
            self._next_gps += self.gps_period
            if "gps" in self.ports:
                self.ports["gps"].rx += self.nmea(self._next_gps - self.gps_period).encode()
        if self.t >= self._next_scan:
            self._next_scan += self.scan_period
            if "sick" in self.ports and not self.cut.get("laser_data"):
                if not self.frozen:
                    self._scan = FLAT_MM + np.rint(self.rng.normal(0.0, 5.0, FLAT_MM.size)).astype(int)
                self.ports["sick"].rx += self.sick.scan_bytes(self._scan)

    def nmea(self, t):
        lat, lon = self.frame.to_geodetic(self.x + self.gps_jump_m, self.y)
        utc = 43200.0 + t
        hh, mm, ss = int(utc // 3600), int(utc % 3600 // 60), utc % 60

        def dm(v, width):
            deg = int(abs(v))
            return f"{deg:0{width}d}{(abs(v) - deg) * 60:09.6f}"

        stamp = f"{hh:02d}{mm:02d}{ss:05.2f}"
        ns, ew = ("N" if lat >= 0 else "S"), ("E" if lon >= 0 else "W")
        gga = f"GPGGA,{stamp},{dm(lat, 2)},{ns},{dm(lon, 3)},{ew},2,09,0.9,30.0,M,-32.0,M,,"
        rmc = f"GPRMC,{stamp},A,{dm(lat, 2)},{ns},{dm(lon, 3)},{ew},0.0,0.0,150611,,,D"
        return nmea_sentence(gga) + nmea_sentence(rmc)


class EstopButton:
    def __init__(self):
        self.down = False

    def pressed(self, now_s):
        return self.down


def config(mode="manual", **safety):
    conf = ChairConfig(
        devices=DevicesConf(
            GpsConf(port="fake://gps", configure=False),
            SickConf(port="fake://sick"),
            RoboteqConf(port="fake://roboteq"),
        ),
        route=RouteConf(gpx=GPX),
        controller=ControllerChoice(classical=ControllerConf(mode=mode)),
    )
    if safety:
        conf = dataclasses.replace(conf, safety=dataclasses.replace(conf.safety, **safety))
    return conf


def make_chair(conf=None, controller=None, log_writer=None, clock=None):
    conf = conf or config()
    clock = clock or SimClock(100.0)
    controller = controller or make_controller(conf.controller)
    pts = controller.path_points(ROUTE) if hasattr(controller, "path_points") else ROUTE.xy_m
    d = pts[1] - pts[0]
    start = Pose2D(float(pts[0][0]), float(pts[0][1]), math.atan2(d[1], d[0]))
    world = FakeChair(clock, start)
    c = conf.devices
    devices = Devices(
        GarminGps(c.gps, world.opener),
        SickLms(c.laser, world.opener),
        RoboteqDrive(c.drive, world.opener),
        EstopButton(),
    )
    for dev in devices.named().values():
        dev.open(clock.now())
    rt = Runtime(conf, devices, controller, clock, log_writer, route=ROUTE, start=start)
    return rt, world, clock


def run_until(rt, clock, pred, limit_s=20.0):
    t_end = clock.now() + limit_s
    while clock.now() < t_end:
        rt.run(rt.period_s)
        if pred():
            return rt.frame.t_s  # the time of the tick that met it
    raise AssertionError("condition not reached")


def distance_at(world, t):
    """Distance the chair had travelled at time ``t`` (from the world's trace)."""
    return next(d for tt, _, d in world.trace if tt >= t - 1e-9)


def drive_full_ahead(rt, world, clock):
    """Arm (neutral stick), then full stick until the chair runs steadily at v_max."""
    run_until(rt, clock, lambda: rt.decision.state in ("idle", "run"))
    world.stick = (1.0, 0.0)
    run_until(rt, clock, lambda: rt.sent.v_m_s >= rt.config.limiter.v_max_m_s - 1e-9)
    rt.run(0.5)


def test_startup_no_motion_until_healthy_and_neutral():
    rt, world, clock = make_chair(config("manual"))
    world.stick = (0.8, 0.0)  # a stick held at power-on must not move the chair
    rt.run(5.0)
    assert rt.decision.state == "startup" and "joystick not neutral" in rt.decision.reasons
    assert world.odo_m == 0.0 and world.roboteq.commanded == [0, 0]
    world.stick = (0.0, 0.0)
    t_neutral = clock.now()
    t_armed = run_until(rt, clock, lambda: rt.decision.state != "startup")
    assert t_armed - t_neutral >= rt.config.safety.startup_neutral_s
    # devices not yet configured: the SICK start-up sequence must complete first
    rt2, world2, clock2 = make_chair(config("manual"))
    world2.cut["sick"] = True
    rt2.run(3.0)
    assert rt2.decision.state == "startup" and world2.odo_m == 0.0
    assert not rt2.devices.laser.health(clock2.now()).ok


def test_stick_release_stops_within_the_configured_distance():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    world.stick = (0.0, 0.0)
    world.advance_to(clock.now())  # the world integrates lazily, at port reads
    t_rel, d_rel = clock.now(), world.odo_m
    run_until(rt, clock, lambda: world.wheel_speeds() == (0.0, 0.0) and rt.sent.v_m_s == 0.0)
    world.advance_to(clock.now())
    stop_t = next(t for t, v, _ in reversed(world.trace) if v != 0.0)
    distance = world.odo_m - d_rel
    bound = release_stop_distance_m(rt.config.limiter)
    # bound: one tick of latency + braking (deploy.config); RoboteQ commands are quantised to 1/1000 of
    # the wheel speed at full command (1.5 mm/s here), which the chair really drives
    quantum = rt.config.devices.drive.max_wheel_speed_m_s / 1000.0
    assert distance <= rt.config.safety.release_stop_distance_m
    assert distance <= bound + quantum * (stop_t - t_rel)
    # the loop sees the release one tick later (the ?AI reply is read at the next poll): the limiter's
    # own braking from v_max plus that tick, within a tick of speed (wheel command rounding)
    v = rt.config.limiter.v_max_m_s
    expected, t_brake = braking_distance_m(rt.config.limiter, v, latency_ticks=1)
    assert distance == pytest.approx(expected, abs=v * rt.period_s)
    print(
        f"\nstick release at 1.0 m/s: stopped after {distance:.3f} m in {stop_t - t_rel:.2f} s "
        f"(limiter {expected:.3f} m / {t_brake:.2f} s, bound {bound:.3f} m)"
    )


def test_estop_input_stops_at_once_and_latches():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    rt.devices.estop.down = True
    rt.tick()
    assert rt.decision.state == "estop"
    assert world.roboteq.estop and world.roboteq.motor == (0, 0)  # !EX: motors cut in the same tick
    rt.devices.estop.down = False
    rt.run(2.0)
    assert rt.decision.state == "estop"  # stick still full ahead: latched
    world.stick = (0.0, 0.0)
    run_until(rt, clock, lambda: rt.decision.state == "idle")
    assert not world.roboteq.estop and not rt.devices.drive.estop_engaged


def test_laser_stale_brakes_at_emergency_decel():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    world.cut["laser_data"] = True
    last_scan = rt._scan.t_s
    t_stop = run_until(rt, clock, lambda: rt.decision.state == "stop")
    assert any("laser stale" in r for r in rt.decision.reasons) and rt.decision.brake
    reaction = t_stop - last_scan
    max_age = rt.config.safety.laser_max_age_s
    assert max_age < reaction <= max_age + rt.period_s + 1e-9
    t_rest = run_until(rt, clock, lambda: world.wheel_speeds() == (0.0, 0.0))
    world.advance_to(clock.now())
    d0 = distance_at(world, t_stop)
    v, a = rt.config.limiter.v_max_m_s, rt.config.limiter.emergency_decel_m_s2
    # emergency profile: v_k = v - k a dt, applied for one tick each
    expected = sum(max(v - k * a * rt.period_s, 0.0) for k in range(1, 20)) * rt.period_s
    assert world.odo_m - d0 == pytest.approx(expected, abs=0.01)
    print(
        f"\nlaser lost: stop decided {reaction:.2f} s after the last scan, at rest {t_rest - t_stop:.2f} s "
        f"and {world.odo_m - d0:.3f} m later"
    )


def test_frozen_laser_brakes_at_emergency_decel():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    world.frozen = True  # fresh telegrams, the last scan's values
    last_real = rt._scan.t_s
    t_stop = run_until(rt, clock, lambda: rt.decision.state == "stop")
    assert any("laser frozen" in r for r in rt.decision.reasons) and rt.decision.brake
    assert not any("stale" in r for r in rt.decision.reasons)
    n, scan_dt = rt.config.safety.laser_frozen_repeats, world.scan_period
    reaction = t_stop - last_real  # the n-th repeat arrives n scan periods after the last real scan
    assert n * scan_dt - 1e-9 <= reaction <= n * scan_dt + rt.period_s + 1e-9
    world.advance_to(clock.now())
    d0 = distance_at(world, t_stop)
    run_until(rt, clock, lambda: world.wheel_speeds() == (0.0, 0.0))
    world.advance_to(clock.now())
    v, a = rt.config.limiter.v_max_m_s, rt.config.limiter.emergency_decel_m_s2
    expected = sum(max(v - k * a * rt.period_s, 0.0) for k in range(1, 20)) * rt.period_s
    assert world.odo_m - d0 == pytest.approx(expected, abs=0.01)
    print(f"\nlaser frozen: stop decided {reaction:.2f} s after the last real scan, {world.odo_m - d0:.3f} m to rest")


def test_decision_to_dict_is_asdict():
    from deploy.runtime import decision_to_dict
    from deploy.safety import Decision

    for d in (Decision("run", False, False, None, True), Decision("stop", True, True, 0.0, False, True, ("a", "b"))):
        assert decision_to_dict(d) == dataclasses.asdict(d) | {"reasons": list(d.reasons)}


def test_motor_controller_silent_detected_and_limiter_reset():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    world.cut["roboteq"] = True  # cable cut: the controller hears nothing, we hear nothing
    t_cut = clock.now()
    t_det = run_until(rt, clock, lambda: rt.decision.state == "stop")
    rx_timeout = rt.config.devices.drive.rx_timeout_s
    last_rx = rt.devices.drive.last_rx_s  # the reply read at the tick before the cut
    assert rx_timeout < t_det - last_rx <= rx_timeout + rt.period_s + 1e-9
    assert any("motor controller" in r for r in rt.decision.reasons)
    assert world.roboteq.watchdog_expired and world.roboteq.motor == (0, 0)  # its own ^RWD stopped it
    assert rt.sent.v_m_s == 0.0  # the limiter restarts from rest: no jump when the link returns
    watchdog_s = rt.config.devices.drive.watchdog_ms / 1000.0
    moving = [t for t, v, _ in world.trace if v != 0.0]
    assert moving[-1] - t_cut <= watchdog_s + rt.period_s
    print(
        f"\nmotor controller lost: motors stopped by ^RWD {moving[-1] - t_cut:.2f} s after the cut, "
        f"detected {t_det - t_cut:.2f} s after it"
    )


def test_gps_loss_reduces_speed_then_recovers():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    world.cut["gps"] = True
    t_cut = clock.now()
    t_deg = run_until(rt, clock, lambda: rt.decision.state == "degraded")
    cap = rt.config.safety.degraded_speed_m_s
    rt.run(2.0)
    assert rt.sent.v_m_s == pytest.approx(cap)
    world.cut["gps"] = False
    t_back = clock.now()
    t_run = run_until(rt, clock, lambda: rt.decision.state == "run")
    assert t_run - t_back >= rt.config.safety.gps_recover_s
    print(
        f"\nGPS lost: degraded {t_deg - t_cut:.2f} s after the cut (fix age > "
        f"{rt.config.safety.gps_max_age_s} s), full speed {t_run - t_back:.2f} s after it returns"
    )


def test_gps_jump_withheld_from_controller():
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    world.gps_jump_m = 25.0
    run_until(rt, clock, lambda: rt.decision.state == "degraded")
    assert rt.frame.gps is None and any("jump" in r for r in rt.decision.reasons)
    fixes_before = rt.controller.localization.localizer.history
    assert fixes_before is not None
    assert rt.safety.gps.jumps == 1


def test_covariance_bound_from_the_controller_estimate_stops():
    class Wrapped:
        def __init__(self, inner):
            self.inner, self.sigma = inner, 0.1

        def path_points(self, route):
            return self.inner.path_points(route)

        def reset(self, route, start, t_s):
            self.inner.reset(route, start, t_s)

        @property
        def estimate(self):
            e = self.inner.estimate
            return Estimate(e.t_s, e.pose, np.diag([self.sigma**2, self.sigma**2, 0.01]))

        def step(self, frame):
            return self.inner.step(frame)

    conf = config("manual")
    ctl = Wrapped(make_controller(conf.controller))
    rt, world, clock = make_chair(conf, controller=ctl)
    drive_full_ahead(rt, world, clock)
    ctl.sigma = 2.0
    rt.tick()
    assert rt.decision.state == "stop" and not rt.decision.brake
    assert any("position sigma" in r for r in rt.decision.reasons)


def test_overrun_counted_logged_next_tick_late_none_skipped(tmp_path):
    from deploy.log import LogWriter

    class Slow:
        def __init__(self, inner, clock):
            self.inner, self.clock, self.k = inner, clock, 0

        def reset(self, route, start, t_s):
            self.inner.reset(route, start, t_s)

        def path_points(self, route):
            return self.inner.path_points(route)

        def step(self, frame):
            self.k += 1
            if self.k in (20, 21, 40):
                self.clock.advance(0.25)  # this tick computes for 2.5 periods
            return self.inner.step(frame)

    conf = config("manual")
    clock = SimClock(100.0)
    writer = LogWriter(tmp_path / "s.mcap", conf.log)
    ctl = Slow(make_controller(conf.controller), clock)
    rt, _world, clock = make_chair(conf, controller=ctl, log_writer=writer, clock=clock)
    rt.run(6.0)
    rt.shutdown()
    assert rt.overruns == 3
    logged = read_log(tmp_path / "s.mcap")
    ticks = [m.data for m in logged.topic("/tick")]
    overruns = [m for m in logged.topic("/health") if m.data["event"] == "overrun"]
    assert len(overruns) == 3
    times = [t["t_s"] for t in ticks]
    gaps = np.diff(times)
    assert gaps.min() >= rt.period_s - 1e-9  # never closer than a period (limiter assumption)
    late = [t for t in ticks if t["late_s"] > 1e-9]
    assert len(late) == 3 and all(t["late_s"] == pytest.approx(0.15) for t in late)
    # 6 s: 60 periods, minus the 3 x 0.15 s lost to the late ticks, none skipped
    lost = sum(t["late_s"] for t in late)
    assert len(ticks) == pytest.approx(60 - lost / rt.period_s, abs=1)


def test_controller_exception_stops_and_loop_continues():
    class Broken:
        def reset(self, route, start, t_s):
            pass

        def step(self, frame):
            raise RuntimeError("bug")

    rt, _world, _clock = make_chair(config("manual"), controller=Broken())
    rt.run(3.0)
    assert rt.controller_errors == rt.ticks and rt.sent.v_m_s == 0.0


def test_merge_odometry_weights_by_duration():
    from classic.types import Odometry

    a, b = Odometry(1.0, 1.0, 0.1, 0.1, 5, 5), Odometry(1.3, 0.5, 0.4, 0.2, 9, 11)
    m = merge_odometry([a, b])
    assert m.t_s == 1.3 and m.dt_s == pytest.approx(0.3) and (m.left_ticks, m.right_ticks) == (9, 11)
    assert m.v_m_s * m.dt_s == pytest.approx(1.0 * 0.1 + 0.5 * 0.2)
    assert m.omega_rad_s * m.dt_s == pytest.approx(0.1 * 0.1 + 0.4 * 0.2)


def test_unknown_controller_and_unsafe_limits_rejected():
    with pytest.raises(ConfigError, match="not one of"):
        make_controller(ControllerChoice(name="nope"))
    with pytest.raises(ConfigError):
        dataclasses.replace(config(), safety=dataclasses.replace(config().safety, release_stop_distance_m=0.5))


CHAIR_YAML = """
devices:
  gps: {port: "loop://", baud: 19200}
  laser: {port: "loop://", baud: 38400}
  drive: {port: "loop://", watchdog_ms: 300}
route:
  gpx: ROUTE
  start: {bearing_deg: 90.0}
controller:
  name: classical
  classical: {mode: manual}
log: {flush_s: 0.5, fsync: false}
"""


def test_chair_yaml_and_deploy_cli_on_loop_ports(tmp_path, capsys):
    import json as _json
    from pathlib import Path

    from deploy.config import load_chair_config
    from wheelnav.cli import main

    gpx = Path(GPX).resolve()
    (tmp_path / "chair.yaml").write_text(CHAIR_YAML.replace("ROUTE", str(gpx)))
    conf = load_chair_config(tmp_path / "chair.yaml")
    assert conf.devices.drive.watchdog_ms == 300 and conf.controller.classical.mode == "manual"
    bad = CHAIR_YAML.replace("ROUTE", str(gpx)).replace("watchdog_ms", "watchdog")
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(ConfigError, match="watchdog"):
        load_chair_config(tmp_path / "bad.yaml")
    assert main(["deploy", "--config", str(tmp_path / "bad.yaml")]) == 2
    # loop:// echoes our own bytes: no device answers properly, so the interlock never releases
    code = main(
        [
            "deploy",
            "--config",
            str(tmp_path / "chair.yaml"),
            "--duration",
            "0.5",
            "--json",
            "--log-dir",
            str(tmp_path / "logs"),
        ]
    )
    assert code == 0
    out = _json.loads(capsys.readouterr().out)
    assert out["state"] == "startup" and out["ticks"] >= 3
    logged = read_log(out["log"])
    assert logged.complete and len(logged.topic("/tick")) == out["ticks"]
    assert all(
        m.data["sent"]["v_m_s"] == 0.0 and m.data["decision"]["state"] == "startup" for m in logged.topic("/tick")
    )
    assert logged.session["start"]["theta_rad"] == pytest.approx(0.0)  # bearing 90° = east


def test_kidnapped_chair_stops_restarts_from_gps_and_rejoins_ahead():
    """§3.7.2 on the chair: carried 15 m along the route (the wheels see nothing), the autonomous
    controller stops, restarts from GPS once still, and drives on from the nearest point ahead."""
    rt, world, clock = make_chair(config("autonomous"))
    ctl = rt.controller
    run_until(rt, clock, lambda: rt.decision.state in ("idle", "run"))
    run_until(rt, clock, lambda: world.odo_m > 3.0, limit_s=30.0)
    pts = ctl.path_points(ROUTE)
    k = int(np.argmin(np.hypot(pts[:, 0] - world.x, pts[:, 1] - world.y)))
    seg = np.hypot(*np.diff(pts, axis=0).T)
    j = k + int(np.searchsorted(np.cumsum(seg[k:]), 15.0))  # 15 m on along the path
    index_before = ctl.nav_index
    world.advance_to(clock.now())
    world.x, world.y = float(pts[j][0]), float(pts[j][1])  # the transport: no wheel counts
    odo_at_kidnap, t_kidnap = world.odo_m, clock.now()
    t_lost = run_until(rt, clock, lambda: ctl.localization.lost, limit_s=20.0)
    world.advance_to(clock.now())
    odo_at_lost = world.odo_m
    # the supervisor holds the jumped fixes back from the filter (10 s), but the watch sees them (Frame.gps_withheld):
    # lost after its 2 s of far fixes, not after the supervisor's 10 s
    assert t_lost - t_kidnap < 4.0 and odo_at_lost - odo_at_kidnap < 2.0
    # the watch confirms the transport at rest: the chair stops, then 30 s of consistent far fixes with no
    # odometry travel (KidnapWatchConf.confirm_s) before the restart
    run_until(rt, clock, lambda: bool(ctl.localization.restarts), limit_s=40.0)
    world.advance_to(clock.now())
    assert world.odo_m - odo_at_lost < 0.5  # stopped once lost: only the braking
    est = ctl.estimate.pose
    assert math.hypot(est.x_m - world.x, est.y_m - world.y) < 1.0
    assert ctl.nav_index > index_before + 5  # rejoined ahead, not back where it was lifted
    run_until(rt, clock, lambda: world.odo_m > odo_at_kidnap + 3.0, limit_s=30.0)  # and drives on
    assert not ctl.localization.lost
    print(
        f"\nkidnap 15 m: lost after {odo_at_lost - odo_at_kidnap:.2f} m driven, restarted "
        f"{ctl.localization.restarts[0] - t_lost:.1f} s later, point {index_before} -> {ctl.nav_index}"
    )


def test_confirmed_known_point_reanchors_only_when_parked():
    """§2.18.2 on the chair: the user's confirmation re-takes the GPS bias when parked, not while driving."""
    rt, world, clock = make_chair(config("manual"))
    drive_full_ahead(rt, world, clock)
    assert not rt.confirm_known_point((world.x, world.y))  # moving: refused
    world.stick = (0.0, 0.0)
    rt.run(3.0)
    loc = rt.controller.localization
    age = loc.anchor_age_s(clock.now())
    assert rt.confirm_known_point((world.x, world.y))
    assert loc.anchor_age_s(clock.now()) < age
    est = rt.controller.estimate.pose
    assert math.hypot(est.x_m - world.x, est.y_m - world.y) < 0.05


def test_start_from_gps_places_the_chair_before_it_drives():
    """§B.3 step 2 on the chair: ``start: {from_gps: true}``: no pose given; the first fix at rest places it."""
    from deploy.config import StartConf

    conf = config("autonomous")
    conf = dataclasses.replace(conf, route=dataclasses.replace(conf.route, start=StartConf(from_gps=True)))
    rt, world, clock = make_chair(conf)
    rt2 = Runtime(conf, rt.devices, rt.controller, clock, None, route=ROUTE)  # the config's start: none
    assert rt2.start is None and not rt2.controller.localization.start_known
    run_until(rt2, clock, lambda: rt2.controller.localization.start_known, limit_s=15.0)
    est = rt2.controller.estimate.pose
    assert math.hypot(est.x_m - world.x, est.y_m - world.y) < 1.0  # the fake GPS has no bias
    rt2.run(5.0)  # no bias anchor: the position σ is the GPS bias' (~1.8 m), the supervisor holds it
    assert world.odo_m == 0.0 and any("position sigma" in r for r in rt2.decision.reasons)
    assert rt2.confirm_known_point()  # the user confirms it stands at the route's start (§2.18.2)
    run_until(rt2, clock, lambda: world.odo_m > 2.0, limit_s=30.0)
    with pytest.raises(ConfigError, match="from_gps"):
        StartConf(from_gps=True, bearing_deg=90.0)


def test_an_implausible_joystick_is_unknown_not_its_last_good_reading():
    """A short on the forward input (≈ 5.1 V, outside the plausibility window) while the stick was
    neutral: the runtime drops the stick (no joystick sample) rather than keep the last neutral one, so the
    neutral time the supervisor needs to re-arm starts only once the input is plausible again."""
    rt, world, clock = make_chair(config("manual"))
    run_until(rt, clock, lambda: rt.decision.state in ("idle", "run"))
    rt.run(1.0)  # neutral for a while: the re-arm timer has run
    world.stick = (1.3, 0.0)  # 2500 + 2000 x 1.3 = 5100 mV: a short
    run_until(rt, clock, lambda: rt.devices.drive.joystick_fault is not None)
    rt.run(0.5)
    assert rt._joy is None and rt.decision.state not in ("idle", "run")
    world.stick = (0.0, 0.0)
    t_clear = clock.now()
    t_armed = run_until(rt, clock, lambda: rt.decision.state in ("idle", "run"))
    assert t_armed - t_clear >= rt.config.safety.startup_neutral_s


def test_garbage_is_collected_between_ticks_not_inside_them():
    import gc

    rt, _world, _clock = make_chair(config("manual"))
    enabled_in_tick = []
    tick = rt.tick
    rt.tick = lambda late_s=0.0: (enabled_in_tick.append(gc.isenabled()), tick(late_s))[1]
    was = gc.isenabled()
    rt.run(1.0)
    assert len(enabled_in_tick) == 10 and not any(enabled_in_tick)  # deploy.collector: off in every tick
    assert rt.collector.collections == 10  # one collection after each
    assert gc.isenabled() == was and rt.summary()["gc_max_ms"] >= 0.0
