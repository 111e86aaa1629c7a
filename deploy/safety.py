"""The fail-safe supervisor: from device health and sensor ages, what the chair may do this tick.

In the spirit of ISO 7176-14 (powered-wheelchair control systems: no unintended motion, a fault
brings the chair to a safe state). Independent of the controller: it reads the devices' health, the
samples' timestamps, the joystick, the emergency-stop input and the localiser's covariance, and
returns a :class:`Decision` the runtime applies *after* the controller and *before* the limiter.

Fault -> reaction:

- start-up: a device not healthy, no usable fix (``startup_requires_fix``) or the stick not neutral
  for ``startup_neutral_s`` -> ``startup``: no motion;
- emergency-stop input -> ``estop``: brake at the emergency decel, RoboteQ ``!EX`` (latched until
  released and the stick neutral);
- laser stale (> ``laser_max_age_s``) or laser device down -> ``stop``, braking at the emergency
  decel (no curb detection without it);
- laser frozen: ``laser_frozen_repeats`` new scans in a row bit-identical to the one before them
  (a scanner or adapter re-sending its last telegram: fresh timestamps, stale content) -> ``stop``,
  braking at the emergency decel, as a stale laser. A real LMS 2xx never does this: each of its
  range values carries a statistical error (σ ≈ 5 mm in mm mode, datasheet), so two scans of the
  ground and curbs with even a few tens of returning beams agree to the millimetre on every beam
  with a probability far below 1e-20; a tilted laser always sees the ground, so an all-no-return
  scan (identical by construction) is a fault too;
- motor controller not healthy (silent, refused configuration, encoder or joystick fault: the
  RoboteQ's health) -> ``stop``, braking at the emergency decel; a silent controller's ``^RWD``
  watchdog has stopped the motors, so the limiter restarts from rest;
- no joystick reading (none yet, or the driver found it implausible: out of window, stuck, tracks
  disagreeing) -> ``stop``, braking at the emergency decel (the user's input is unknown);
- GPS stale, no fix, HDOP too high, a jump > N σ against odometry, off the route corridor, receiver
  down -> ``degraded``: odometry only, speed capped at ``degraded_speed_m_s``, the bad fix withheld
  from the controller; plausible fixes for ``gps_recover_s`` end it (jumped ones consistent for
  ``gps_jump_accept_s`` become the new reference);
- position σ of the localiser's covariance > ``max_position_sigma_m`` (without a covariance from the
  controller: degraded longer than ``max_dead_reckoning_s``) -> ``stop`` at the normal decel;
- stick released while the dead-man applies (manual mode) -> ``idle``: zero command at the limiter's
  normal decel.

After a ``stop``/``estop`` the chair stays in ``hold`` until every fault has cleared *and* the stick
reads neutral (no motion resumes under a deflected stick).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from classic.errors import ConfigError
from classic.gps.geo import distance_m, distance_upper_bound_m
from classic.localization import LocalizerConf, gps_sigma_m
from classic.types import Command, Estimate, GpsFix, Joystick, Odometry

log = logging.getLogger(__name__)

State = Literal["startup", "run", "idle", "degraded", "hold", "stop", "estop"]


@dataclass(frozen=True)
class SafetyConf:
    """Fail-safe thresholds (SI units)."""

    deadband: float = 0.05
    """Stick deflection at or below which it reads neutral (classic.arbitration.arbiter.ArbiterConf.deadband)."""
    startup_neutral_s: float = 0.5
    """Start-up and re-arm: the stick must read neutral this long (continuously) before motion."""
    startup_requires_fix: bool = True
    """Start-up also waits for a usable GPS fix (off: start on odometry, at the degraded speed)."""
    laser_max_age_s: float = 0.3
    """A scan older than this stops the chair: no curb detection without it. A scan's age at the tick
    (its time stamp is the start of its transmission, deploy.drivers.sick) is up to 13 ms of sweep
    (75 Hz) + 97 ms on the wire (181 values at 38400 baud) + one 0.1 s poll period + jitter, about
    0.21 s: 0.3 s leaves one period of slack (0.2 s would do over RS-422 at 500 kbaud: 3 ms)."""
    laser_frozen_repeats: int = 2
    """This many new scans in a row bit-identical to their predecessor = a frozen laser (stop); at
    10 Hz the stop comes 0.2 s after the last real scan, before the stale-laser bound (0: check off)."""
    gps_max_age_s: float = 1.0
    """A fix older than this (5 epochs at 5 Hz) is stale."""
    gps_max_hdop: float = 8.0
    gps_jump_sigmas: float = 5.0
    """A fix farther from the previous plausible one than the odometry distance plus N σ is a jump."""
    gps_jump_slack_m: float = 0.5
    gps_route_gate_m: float | None = 30.0
    """A fix farther than this from the route polyline is implausible (None: no gate)."""
    gps_recover_s: float = 2.0
    """Plausible fixes for this long end the degraded mode."""
    gps_jump_accept_s: float = 10.0
    """Consistent jumped fixes for this long become the new reference (the receiver's error really
    changed, or the chair was carried off: classic.localization.kidnap then restarts it from GPS).
    Longer than a multipath excursion met while driving (seconds: a 2 s acceptance let an 8 s, 30 m
    jump pass as a transport, and the restart from the jumped fix sent the chair to the wrong part of
    the route); a real transport is recognised this much later, the chair driving at
    ``degraded_speed_m_s`` on odometry meanwhile, its laser reflexes on."""
    degraded_speed_m_s: float = 0.4
    max_position_sigma_m: float = 1.5
    """Stop when the localiser's position σ (largest axis of the covariance ellipse) exceeds this."""
    max_dead_reckoning_s: float = 120.0
    """Without a covariance from the controller: stop after this long degraded."""
    deadman: Literal["auto", "on", "off"] = "auto"
    """Released stick = stop. ``auto``: on in the ``manual`` mode only (in ``semi_autonomous`` the
    navigator takes over on release, §C.3)."""
    release_stop_distance_m: float = 1.0
    """Dead-man: the chair must be at rest within this distance of the release (checked against the
    limiter's braking distance from v_max plus one tick of latency when the config loads)."""
    gps_sigma: LocalizerConf = field(default_factory=LocalizerConf)
    """How a fix's σ is read (HPE / HDOP / default: classic.localization.gps_sigma_m)."""

    def __post_init__(self) -> None:
        for name in (
            "startup_neutral_s",
            "laser_max_age_s",
            "gps_max_age_s",
            "gps_max_hdop",
            "gps_jump_sigmas",
            "gps_jump_slack_m",
            "gps_recover_s",
            "gps_jump_accept_s",
            "degraded_speed_m_s",
            "max_position_sigma_m",
            "max_dead_reckoning_s",
            "release_stop_distance_m",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"SafetyConf.{name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.laser_frozen_repeats, int) and self.laser_frozen_repeats >= 0):
            raise ConfigError(
                f"SafetyConf.laser_frozen_repeats must be an integer >= 0, got {self.laser_frozen_repeats!r}"
            )
        if not 0.0 <= self.deadband < 1.0:
            raise ConfigError(f"SafetyConf.deadband must be in [0, 1), got {self.deadband}")
        if self.gps_route_gate_m is not None and not self.gps_route_gate_m > 0:
            raise ConfigError("SafetyConf.gps_route_gate_m must be > 0 or null")
        if self.deadman not in ("auto", "on", "off"):
            raise ConfigError(f"SafetyConf.deadman must be auto, on or off, got {self.deadman!r}")


@dataclass(frozen=True)
class SafetyInputs:
    """What the supervisor reads at one tick (loop clock ``t_s``)."""

    t_s: float
    health_ok: Mapping[str, bool]
    """Per device (``gps``, ``laser``, ``drive``): its :class:`~deploy.drivers.base.Health` ``ok``."""
    joystick: Joystick | None
    """The latest stick reading, None if none was ever read."""
    laser_t_s: float | None
    """Time of the latest scan, None if none."""
    gps: GpsFix | None
    """The latest fix received (any age), None if none."""
    odometry: Odometry | None = None
    """The odometry measured since the previous tick (for the GPS jump gate), None if none."""
    estop: bool = False
    estimate: Estimate | None = None
    """The controller's localiser estimate, if it exposes one."""
    laser_ranges: np.ndarray | None = None
    """The latest scan's ranges (m) (for the frozen-scan check), None if none."""
    health_detail: Mapping[str, str] = field(default_factory=dict)
    """Per device: why it is not healthy (its Health.detail), named in the reasons."""


@dataclass(frozen=True)
class Decision:
    """The supervisor's verdict for one tick."""

    state: State
    stop: bool
    """Command zero (at the limiter's normal deceleration unless ``brake``)."""
    brake: bool
    """Stop request: brake at the emergency deceleration (deploy.limiter)."""
    speed_cap_m_s: float | None
    gps_usable: bool
    """Pass the latest fix to the controller (fresh and plausible)."""
    reset_motion: bool = False
    """The motor controller stopped the motors itself: the limiter restarts from rest."""
    reasons: tuple[str, ...] = ()


class GpsMonitor:
    """Staleness, quality and plausibility of the GPS fixes (jump gate against odometry, route corridor)."""

    def __init__(self, conf: SafetyConf, route_xy_m: np.ndarray | None = None, frame=None):
        self.conf = conf
        self.frame = frame
        self._line = None
        if route_xy_m is not None and frame is not None and conf.gps_route_gate_m is not None:
            from shapely.geometry import LineString

            self._line = LineString(np.asarray(route_xy_m, float))
        self._ref: GpsFix | None = None
        self._odo_since_ref_m = 0.0
        self._candidate: GpsFix | None = None
        self._candidate_since: float | None = None
        self._odo_since_candidate_m = 0.0
        self._last_key = None
        self._last_verdict: str | None = "no fix yet"
        self.jumps = 0

    def _sigma(self, fix: GpsFix) -> float:
        return gps_sigma_m(fix, self.conf.gps_sigma)

    def _gate(self, a: GpsFix, b: GpsFix, odo_m: float) -> tuple[float | None, float]:
        """(geodesic distance a-b m, or None when it is certainly within the gate; the gate m)."""
        sigma = math.hypot(self._sigma(a), self._sigma(b))
        gate = odo_m + self.conf.gps_jump_sigmas * sigma + self.conf.gps_jump_slack_m
        if distance_upper_bound_m(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg) < gate - 1e-6:
            return None, gate  # the usual case: no need for the exact geodesic (GeographicLib, ~15 nm)
        return distance_m(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg), gate

    def update(self, t_s: float, fix: GpsFix | None, odometry: Odometry | None) -> str | None:
        """None when the latest fix is usable now, else why not."""
        if odometry is not None:
            step = abs(odometry.v_m_s) * odometry.dt_s
            self._odo_since_ref_m += step
            self._odo_since_candidate_m += step
        if fix is None:
            return "no fix yet"
        key = (fix.t_s, fix.utc_s, fix.lat_deg, fix.lon_deg)
        if key != self._last_key:
            self._last_key = key
            self._last_verdict = self._judge(fix)
        if t_s - fix.t_s > self.conf.gps_max_age_s:
            return f"fix stale ({t_s - fix.t_s:.2f} s > {self.conf.gps_max_age_s:.2f} s)"
        return self._last_verdict

    def _judge(self, fix: GpsFix) -> str | None:
        c = self.conf
        if not fix.has_fix:
            return "no fix"
        if fix.hdop is not None and fix.hdop > c.gps_max_hdop:
            return f"HDOP {fix.hdop:.1f} > {c.gps_max_hdop:.1f}"
        if self._line is not None:
            from shapely.geometry import Point

            x, y = self.frame.to_local(fix.lat_deg, fix.lon_deg)
            off = self._line.distance(Point(float(x), float(y)))
            if off > c.gps_route_gate_m:
                return f"fix {off:.1f} m off the route (gate {c.gps_route_gate_m:.1f} m)"
        if self._ref is None:
            self._accept(fix)
            return None
        d, gate = self._gate(self._ref, fix, self._odo_since_ref_m)
        if d is None or d <= gate:
            self._accept(fix)
            return None
        # a jump: the reference stays; consistent jumped fixes for gps_recover_s become the reference
        if self._candidate is not None:
            dc, gate_c = self._gate(self._candidate, fix, self._odo_since_candidate_m)
            if dc is not None and dc > gate_c:
                self._candidate = None
        if self._candidate is None:
            self.jumps += 1
            self._candidate_since = fix.t_s
        self._candidate = fix
        self._odo_since_candidate_m = 0.0
        if fix.t_s - self._candidate_since >= c.gps_jump_accept_s:
            log.warning("GPS: jumped position held %.1f s: taken as the new reference", c.gps_jump_accept_s)
            self._accept(fix)
            return None
        return f"GPS jump {d:.1f} m > gate {gate:.1f} m"

    def _accept(self, fix: GpsFix) -> None:
        self._ref = fix
        self._odo_since_ref_m = 0.0
        self._candidate = None
        self._candidate_since = None


def position_sigma_bound_m(estimate: Estimate) -> float:
    """An upper bound (m) on :func:`position_sigma_m` without the eigen-solver: the square root of
    Gershgorin's bound on the top eigenvalue of the symmetrised cov[0:2, 0:2]; inf unless all finite."""
    (xx, xy), (yx, yy) = np.asarray(estimate.cov, float)[0:2, 0:2].tolist()
    if not all(map(math.isfinite, (xx, xy, yx, yy))):
        return math.inf
    return math.sqrt(max(0.0, max(xx, yy) + abs(0.5 * (xy + yx))))


def position_sigma_m(estimate: Estimate) -> float:
    """Largest standard deviation of the position (m): sqrt of the top eigenvalue of cov[0:2, 0:2]."""
    cov = np.asarray(estimate.cov, float)[0:2, 0:2]
    return float(math.sqrt(max(0.0, float(np.linalg.eigvalsh(0.5 * (cov + cov.T))[-1]))))


class SafetySupervisor:
    """``update(inputs) -> Decision`` every tick; ``mode``: the controller's (manual, autonomous ...)."""

    def __init__(
        self, conf: SafetyConf | None = None, mode: str = "autonomous", route_xy_m: np.ndarray | None = None, frame=None
    ):
        self.conf = conf or SafetyConf()
        self.mode = mode
        self.deadman = self.conf.deadman == "on" or (self.conf.deadman == "auto" and mode == "manual")
        self.gps = GpsMonitor(self.conf, route_xy_m, frame)
        self.armed = False
        self.holding = False
        self.estop_latched = False
        self._neutral_since: float | None = None
        self._gps_bad_since: float | None = None
        self._gps_good_since: float | None = None
        self._drive_was_ok = False
        self._scan_t: float | None = None
        self._scan_key: bytes | None = None
        self.scan_repeats = 0
        """New scans in a row bit-identical to the one before them."""
        self.decision: Decision | None = None

    def update(self, inp: SafetyInputs) -> Decision:
        c = self.conf
        t = inp.t_s
        neutral = inp.joystick is not None and inp.joystick.is_neutral(c.deadband)
        if neutral:
            if self._neutral_since is None:
                self._neutral_since = t
        else:
            self._neutral_since = None
        settled = neutral and t - self._neutral_since >= c.startup_neutral_s

        gps_why = self.gps.update(t, inp.gps, inp.odometry)
        if not inp.health_ok.get("gps", False):
            detail = inp.health_detail.get("gps")
            gps_why = gps_why or ("GPS receiver not healthy" + (f": {detail}" if detail else ""))
        degraded = self._degraded(t, gps_why)

        stops: list[str] = []
        brake = False
        reset = False
        drive_ok = inp.health_ok.get("drive", False)
        if not drive_ok:
            why = inp.health_detail.get("drive")
            stops.append(f"motor controller: {why}" if why else "motor controller silent or not configured")
            reset = self._drive_was_ok
            brake = True
        self._drive_was_ok = drive_ok
        laser_age = math.inf if inp.laser_t_s is None else t - inp.laser_t_s
        if laser_age > c.laser_max_age_s or not inp.health_ok.get("laser", False):
            stops.append(
                f"laser stale ({laser_age:.2f} s > {c.laser_max_age_s:.2f} s)"
                if laser_age > c.laser_max_age_s
                else f"laser not healthy: {inp.health_detail['laser']}"
                if inp.health_detail.get("laser")
                else "laser not healthy"
            )
            brake = True
        if self._frozen(inp):
            stops.append(f"laser frozen ({self.scan_repeats + 1} identical scans)")
            brake = True
        if inp.joystick is None:
            stops.append("no joystick reading")
            brake = True
        if inp.estimate is not None:
            # the eigenvalue only when the bound does not already say it is within (a 0.1 % margin for
            # the solver's rounding)
            within = position_sigma_bound_m(inp.estimate) <= 0.999 * c.max_position_sigma_m
            sigma = 0.0 if within else position_sigma_m(inp.estimate)
            if sigma > c.max_position_sigma_m:
                stops.append(f"position sigma {sigma:.2f} m > {c.max_position_sigma_m:.2f} m")
        elif degraded and self._gps_bad_since is not None and t - self._gps_bad_since > c.max_dead_reckoning_s:
            stops.append(f"dead reckoning for more than {c.max_dead_reckoning_s:.0f} s")

        if inp.estop:
            self.estop_latched = True
        if self.estop_latched and not inp.estop and settled:
            self.estop_latched = False
            log.info("emergency stop released")

        usable = gps_why is None
        if self.estop_latched:
            self.holding = True
            reasons = ("emergency stop" if inp.estop else "emergency stop latched: stick to neutral", *stops)
            return self._out(Decision("estop", True, True, 0.0, usable, reset, reasons))
        if not self.armed:
            why = list(stops)
            if c.startup_requires_fix and gps_why is not None:
                why.append(f"GPS: {gps_why}")
            if not settled:
                why.append("joystick not neutral")
            if not why:
                self.armed = True
                log.info("start-up checks passed: motion allowed")
            else:
                return self._out(Decision("startup", True, brake, 0.0, usable, reset, tuple(why)))
        if stops:
            self.holding = True
            return self._out(Decision("stop", True, brake, 0.0, usable, reset, tuple(stops)))
        if self.holding:
            if not settled:
                return self._out(
                    Decision("hold", True, False, 0.0, usable, False, ("faults cleared: stick to neutral to resume",))
                )
            self.holding = False
            log.info("faults cleared and stick neutral: motion allowed")
        if self.deadman and neutral:
            return self._out(Decision("idle", True, False, 0.0, usable, False, ("stick released",)))
        if degraded:
            return self._out(
                Decision(
                    "degraded", False, False, c.degraded_speed_m_s, usable, False, (f"GPS: {gps_why or 'recovering'}",)
                )
            )
        return self._out(Decision("run", False, False, None, usable, False, ()))

    def _frozen(self, inp: SafetyInputs) -> bool:
        """Count new scans bit-identical to the previous one; frozen at ``laser_frozen_repeats``."""
        n = self.conf.laser_frozen_repeats
        if inp.laser_ranges is not None and inp.laser_t_s is not None and inp.laser_t_s != self._scan_t:
            self._scan_t = inp.laser_t_s
            key = np.ascontiguousarray(inp.laser_ranges).tobytes()
            if key == self._scan_key:
                self.scan_repeats += 1
            else:
                self._scan_key, self.scan_repeats = key, 0
        return n > 0 and self.scan_repeats >= n

    def _degraded(self, t: float, why: str | None) -> bool:
        if why is not None:
            self._gps_good_since = None
            if self._gps_bad_since is None:
                self._gps_bad_since = t
            return True
        if self._gps_bad_since is None:
            return False
        if self._gps_good_since is None:
            self._gps_good_since = t
        if t - self._gps_good_since >= self.conf.gps_recover_s:
            self._gps_bad_since = self._gps_good_since = None
            return False
        return True

    def _out(self, d: Decision) -> Decision:
        if self.decision is None or d.state != self.decision.state or d.reasons != self.decision.reasons:
            log.info("safety: %s (%s)", d.state, "; ".join(d.reasons) or "ok")
        self.decision = d
        return d


def final_command(decision: Decision, limiter, raw: Command) -> Command:
    """What the motors get: the controller's ``raw`` command under ``decision``, through ``limiter``
    (a :class:`deploy.limiter.CommandLimiter`): zero on a stop, braking at the emergency deceleration
    on a stop request, capped in the degraded mode; the limiter restarts from rest after the motor
    controller stopped the motors itself. The chair's runtime, its replay and the simulator all use it."""
    if decision.reset_motion:
        limiter.reset()
    request = Command.stop(f"safety:{decision.state}") if decision.stop else raw
    return limiter.step(request, decision.speed_cap_m_s, stop=decision.brake)
