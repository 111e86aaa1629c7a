"""The 10 Hz runtime on a real (or virtual) chair: read every sensor, build the Frame, step the
controller, apply the safety supervisor and the final limiter, send, log.

``Runtime(config, devices, controller, clock, log)``; ``tick()`` runs one period, ``run(duration_s)``
the scheduled loop. Devices come from :func:`open_devices` (real serial drivers) or anything with the
same interface (the virtual chair, the tests' fakes). The clock is injected (:class:`MonotonicClock`
on the chair, :class:`SimClock` in tests and the virtual chair: no sleeping there).

Scheduling: tick ``k`` is due at ``anchor + k·period``. A tick that ends after the next one was due is
an *overrun*: counted, logged on ``/health`` (``loop``/``overrun``) and the next tick runs at once,
late (its lateness is in ``/tick``); the schedule is re-anchored there, so ticks are never closer
than one period (what :mod:`deploy.limiter` assumes). No tick is skipped.

Controllers: any object with ``reset(route, start, t_s)`` and ``step(frame) -> Command`` (the
policies' interface), chosen by name in :data:`CONTROLLERS` (``"module:factory"``, imported only when
chosen); ``factory(choice: ControllerChoice) -> controller``. A controller that exposes ``estimate``
(an :class:`~classic.types.Estimate`, as ClassicalController does) gives the supervisor its position
covariance. A controller exception stops the chair for that tick (logged), the loop goes on.

Over 500 lines on purpose: the 10 Hz loop and its replay, which must run the same tick code, side by side.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

from classic.config import from_mapping, to_mapping
from classic.errors import ConfigError
from classic.navigation.gpx import load_gpx
from classic.navigation.route import Route
from classic.types import Command, Estimate, Frame, Joystick, LaserScan, Odometry, Pose2D, wrap_angle
from deploy.collector import SlackCollector
from deploy.config import ChairConfig, ControllerChoice
from deploy.limiter import CommandLimiter
from deploy.log import LOG_VERSION, LogWriter, command_to_dict, frame_to_dict
from deploy.safety import Decision, SafetyInputs, SafetySupervisor, final_command

log = logging.getLogger(__name__)

CONTROLLERS: dict[str, str] = {
    "classical": "deploy.runtime:make_classical",
    "learned": "policies.learned:make_policy",
}
"""Controller name -> ``"module:factory"`` (lazy import). ``learned`` is filled in by policies.learned."""
MODEL_CONTROLLERS = ("learned",)
"""Controllers that load a model file: checked by :func:`deploy.model_check.check_model` first."""


# ---- clocks -------------------------------------------------------------------------------------------
class Clock(Protocol):
    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class MonotonicClock:
    """The chair's clock: ``time.monotonic`` and ``time.sleep``."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class SimClock:
    """Simulated time: ``sleep`` advances it; ``advance`` models computing time (tests, virtual chair)."""

    def __init__(self, t0_s: float = 0.0):
        self.t_s = float(t0_s)

    def now(self) -> float:
        return self.t_s

    def sleep(self, seconds: float) -> None:
        self.advance(seconds)

    def advance(self, seconds: float) -> None:
        if seconds > 0:
            self.t_s += seconds


# ---- devices ------------------------------------------------------------------------------------------
class EstopSource(Protocol):
    def pressed(self, now_s: float) -> bool: ...


@dataclass
class Devices:
    """The chair's devices: ``gps`` (``latest(now)``), ``laser`` (poll -> LaserScan), ``drive``
    (poll -> Odometry/Joystick; ``drive``, ``emergency_stop``, ``release``), optional e-stop input."""

    gps: Any
    laser: Any
    drive: Any
    estop: EstopSource | None = None

    def named(self) -> dict[str, Any]:
        return {"gps": self.gps, "laser": self.laser, "drive": self.drive}

    def close(self) -> None:
        for dev in self.named().values():
            try:
                dev.close()
            except Exception:  # closing must not hide the reason we stop
                log.warning("closing %s failed", dev, exc_info=True)


def open_devices(config: ChairConfig, now_s: float = 0.0, opener=None) -> Devices:
    """Build and open the serial drivers of ``config.devices`` (a port that fails is retried by poll)."""
    from deploy.drivers.gps import GarminGps
    from deploy.drivers.roboteq import RoboteqDrive
    from deploy.drivers.sick import SickLms

    d = config.devices
    devices = Devices(GarminGps(d.gps, opener), SickLms(d.laser, opener), RoboteqDrive(d.drive, opener, config.limiter))
    for name, dev in devices.named().items():
        if not dev.open(now_s):
            log.warning("%s: %s did not open yet (retrying)", name, dev.port_url)
    return devices


# ---- controllers --------------------------------------------------------------------------------------
def make_classical(choice: ControllerChoice):
    from classic.controller import ClassicalController

    if choice.params:
        raise ConfigError("controller.params: the classical controller takes its settings under controller.classical")
    return ClassicalController(choice.classical)


def make_controller(choice: ControllerChoice):
    """The controller named ``choice.name`` (see :data:`CONTROLLERS`)."""
    if choice.name not in CONTROLLERS:
        raise ConfigError(f"controller {choice.name!r}: not one of {', '.join(sorted(CONTROLLERS))}")
    module_name, attr = CONTROLLERS[choice.name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"controller {choice.name!r} is not available ({module_name}: {exc})") from exc
    factory = getattr(module, attr, None)
    if factory is None:
        raise ConfigError(f"controller {choice.name!r}: {module_name} has no {attr}()")
    if choice.name in MODEL_CONTROLLERS:
        from deploy.model_check import check_model
        from policies.learned import deploy_model_path

        path = choice.policy or str(deploy_model_path())
        digest = check_model(path, choice.policy_sha256)
        controller = factory(dataclasses.replace(choice, policy=path))
        controller.model_sha256 = digest  # recorded in the session log
        return controller
    return factory(choice)


def resolve_start(config: ChairConfig, route: Route, controller) -> Pose2D | None:
    """The start pose in the route's ENU frame (see deploy.config.StartConf); None with ``from_gps``."""
    s = config.route.start
    if s.from_gps:
        return None
    path = controller.path_points(route) if hasattr(controller, "path_points") else route.xy_m
    if s.lat_deg is not None:
        x, y = route.frame.to_local(s.lat_deg, s.lon_deg)
    elif s.x_m is not None:
        x, y = s.x_m, s.y_m
    else:
        x, y = path[0]
    if s.theta_rad is not None:
        theta = s.theta_rad
    elif s.bearing_deg is not None:
        theta = wrap_angle(math.radians(90.0 - s.bearing_deg))
    else:
        theta = math.atan2(path[1][1] - path[0][1], path[1][0] - path[0][0])
    return Pose2D(float(x), float(y), float(theta))


def route_to_dict(route: Route) -> dict:
    return {
        "name": route.name,
        "lat_deg": route.lat_deg.tolist(),
        "lon_deg": route.lon_deg.tolist(),
        "datum_deg": None if route.datum_deg is None else list(route.datum_deg),
    }


def route_from_dict(d: dict) -> Route:
    datum = d.get("datum_deg")
    return Route(
        [float(v) for v in d["lat_deg"]],
        [float(v) for v in d["lon_deg"]],
        d.get("name", ""),
        None if datum is None else (float(datum[0]), float(datum[1])),
    )


def merge_odometry(samples: list[Odometry]) -> Odometry | None:
    """One Odometry over the union of several periods (speeds weighted by their durations)."""
    if not samples:
        return None
    if len(samples) == 1:
        return samples[0]
    dt = sum(o.dt_s for o in samples)
    last = samples[-1]
    if dt <= 0:
        return last
    v = sum(o.v_m_s * o.dt_s for o in samples) / dt
    w = sum(o.omega_rad_s * o.dt_s for o in samples) / dt
    return Odometry(last.t_s, v, w, dt, last.left_ticks, last.right_ticks)


# ---- the loop -----------------------------------------------------------------------------------------
class Runtime:
    """The 10 Hz loop (module doc). ``route``/``start`` default to the config's."""

    def __init__(
        self,
        config: ChairConfig,
        devices: Devices,
        controller,
        clock: Clock,
        log_writer: LogWriter | None = None,
        route: Route | None = None,
        start: Pose2D | None = None,
        truth=None,
    ):
        self.config = config
        self.truth = truth
        """Optional ``truth(t_s) -> Pose2D | None`` (simulation): logged on ``/pose/true``."""
        self.devices = devices
        self.controller = controller
        self.clock = clock
        self.log = log_writer
        self.route = route or load_gpx(config.route.gpx, config.route.kind)
        self.start = start or resolve_start(config, self.route, controller)
        """None: placed by the controller from the first fix (StartConf.from_gps, §B.3 step 2)."""
        self.period_s = config.period_s
        self.limiter = CommandLimiter(config.limiter)
        self.safety = SafetySupervisor(config.safety, config.mode, self.route.xy_m, self.route.frame)
        self.t0_s = clock.now()
        self.controller.reset(self.route, self.start, self.t0_s)
        self.ticks = 0
        self.overruns = 0
        self.collector = SlackCollector()
        """Garbage collection in the slack after each tick, not inside it (deploy.collector)."""
        self.controller_errors = 0
        self.max_late_s = 0.0
        self.last_tick_s: float | None = None
        """Wall time (s) the last tick took (logged in the next /tick as ``prev_tick_s``)."""
        self._odo = Odometry(self.t0_s, 0.0, 0.0, 0.0)
        self._joy: Joystick | None = None
        self._scan: LaserScan | None = None
        self._health_ok: dict[str, bool | None] = {}
        self._state: str | None = None
        self._estop_sent = False
        self._software_estop = False
        self._stop_requested = False
        self.decision: Decision | None = None
        self.sent = Command.stop("start")
        self.frame: Frame | None = None
        self._foxglove = None
        if self.log is not None:
            from classic.localization.conf import gps_sigma_m
            from deploy.foxglove import FoxgloveTopics

            self._foxglove = FoxgloveTopics(self.log, lambda fix: gps_sigma_m(fix, config.safety.gps_sigma))
            self.log.write(
                "/session",
                self.t0_s,
                {
                    "version": LOG_VERSION,
                    "config": to_mapping(config),
                    "controller": config.controller.name,
                    "policy": config.controller.policy,
                    "policy_sha256": getattr(controller, "model_sha256", None),
                    "route": route_to_dict(self.route),
                    "start": None if self.start is None else dataclasses.asdict(self.start),
                    "t0_s": self.t0_s,
                },
            )

    # -- control from outside (signal handlers, UI) ---------------------------------------------------
    def request_estop(self) -> None:
        """A software emergency stop (e.g. SIGTERM): latched like the hardware input."""
        self._software_estop = True

    def request_stop(self) -> None:
        """End :meth:`run` after the current tick."""
        self._stop_requested = True

    def confirm_known_point(self, xy_m=None) -> bool:
        """§2.18.2, the user's confirmation that the chair is parked at the known point ``xy_m`` (route
        ENU m; None: the start): the controller re-takes the GPS bias there. False when it refused (the
        chair moving, no fresh fix) or has no localisation stage; logged as a ``localization`` event."""
        loc = getattr(self.controller, "localization", None)
        now = self.clock.now()
        done = loc is not None and loc.confirm_known_point(now, xy_m)
        where = "the start" if xy_m is None else f"({float(xy_m[0]):.1f}, {float(xy_m[1]):.1f}) m"
        self._event(now, "localization", "anchored" if done else "anchor_refused", bool(done), f"known point {where}")
        return bool(done)

    # -- one period ---------------------------------------------------------------------------------
    def tick(self, late_s: float = 0.0) -> Command:
        """Read, decide, send, log: one control period at the clock's current time."""
        started = time.perf_counter()
        now = self.clock.now()
        d = self.devices
        d.gps.poll(now)
        for scan in d.laser.poll(now):
            self._scan = scan
        odometry = []
        for sample in d.drive.poll(now):
            if isinstance(sample, Odometry):
                odometry.append(sample)
            elif isinstance(sample, Joystick):
                self._joy = sample
        if getattr(d.drive, "joystick_fault", None):
            self._joy = None  # an implausible stick is unknown: never the last good reading (no re-arm on it)
        new_odo = merge_odometry(odometry)
        if new_odo is not None:
            self._odo = new_odo
        fix, _age = d.gps.latest(now)
        health = {name: dev.health(now) for name, dev in d.named().items()}
        self._health_events(now, health)
        estop = self._software_estop or (d.estop is not None and bool(d.estop.pressed(now)))
        estimate = getattr(self.controller, "estimate", None)
        decision = self.safety.update(
            SafetyInputs(
                now,
                {k: h.ok for k, h in health.items()},
                self._joy,
                None if self._scan is None else self._scan.t_s,
                fix,
                new_odo,
                estop,
                estimate if isinstance(estimate, Estimate) else None,
                None if self._scan is None else self._scan.ranges_m,
                {k: h.detail for k, h in health.items() if not h.ok},
            )
        )
        self.decision = decision
        joystick = self._joy if self._joy is not None else Joystick(now, 0.0, 0.0)
        usable = decision.gps_usable
        frame = Frame(now, self._odo, joystick, fix if usable else None, self._scan, estop, None if usable else fix)
        self.frame = frame
        try:
            raw = self.controller.step(frame)
        except Exception as exc:  # a controller bug must not leave the chair moving
            self.controller_errors += 1
            log.exception("controller failed at t=%.2f s", now)
            self._event(now, "controller", "error", False, f"{type(exc).__name__}: {exc}")
            raw = Command.stop("controller_error")
        self._kidnap_events(now)
        sent = final_command(decision, self.limiter, raw)
        if decision.state == "estop" and not self._estop_sent:
            d.drive.emergency_stop(now)
            self._estop_sent = True
        elif decision.state != "estop" and self._estop_sent:
            d.drive.release(now)
            self._estop_sent = False
        wheels = d.drive.drive(sent.v_m_s, sent.omega_rad_s, now)
        self.sent = sent
        self.ticks += 1
        if decision.state != self._state:
            self._event(
                now,
                "safety",
                decision.state,
                decision.state in ("run", "idle", "degraded"),
                "; ".join(decision.reasons),
            )
            self._state = decision.state
        if self.log is not None:
            self.log.write("/frame", now, frame_to_dict(frame, self.config.log.laser))
            self.log.write(
                "/tick",
                now,
                {
                    "t_s": now,
                    "index": self.ticks,
                    "late_s": late_s,
                    "overruns": self.overruns,
                    "prev_tick_s": self.last_tick_s,
                    "raw": command_to_dict(raw),
                    "sent": command_to_dict(sent),
                    "wheels": [int(w) for w in wheels] if wheels is not None else [],
                    "decision": decision_to_dict(decision),
                },
            )
            est = estimate if isinstance(estimate, Estimate) else None
            self._foxglove.write(now, fix, self._scan, est, None if self.truth is None else self.truth(now))
            self.log.maybe_flush(now, self.period_s)
        self.last_tick_s = time.perf_counter() - started
        return sent

    # -- the scheduled loop ---------------------------------------------------------------------------
    def run(self, duration_s: float | None = None) -> None:
        """Tick every period for ``duration_s`` (None: until :meth:`request_stop`); returns at its end,
        so ``run(a); run(b)`` ticks exactly like ``run(a + b)`` when ``a`` is a multiple of the period."""
        clock, period = self.clock, self.period_s
        self.collector.start()
        try:
            start = clock.now()
            anchor, k = start, 0
            nominal = start  # when the next tick was due on the schedule before any re-anchoring
            while not self._stop_requested:
                due = anchor + k * period
                if duration_s is not None and due - start >= duration_s - 1e-9:
                    break
                now = clock.now()
                if now < due:
                    clock.sleep(due - now)
                late = max(0.0, clock.now() - min(due, nominal))
                self.max_late_s = max(self.max_late_s, late)
                self.tick(late)
                k += 1
                end = clock.now()
                nominal = anchor + k * period
                if end > nominal:
                    self.overruns += 1
                    self._event(
                        end,
                        "loop",
                        "overrun",
                        False,
                        f"tick {self.ticks} took {end - due:.3f} s (period {period:.3f} s); "
                        f"next tick {end - nominal:.3f} s late",
                    )
                    anchor, k = end, 0
                self.collector.after_tick()  # in the slack before the next tick (deploy.collector)
            if duration_s is not None and not self._stop_requested:
                clock.sleep(start + duration_s - clock.now())  # the last period, so runs chain seamlessly
        finally:
            self.collector.stop()

    def shutdown(self) -> None:
        """Command zero, close the devices and the log."""
        now = self.clock.now()
        try:
            self.devices.drive.drive(0.0, 0.0, now)
        finally:
            self.devices.close()
            if self.log is not None:
                self._event(
                    now,
                    "loop",
                    "shutdown",
                    True,
                    f"{self.ticks} ticks, {self.overruns} overruns, {self.controller_errors} errors",
                )
                self.log.close()

    def summary(self) -> dict:
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "max_late_s": self.max_late_s,
            "controller_errors": self.controller_errors,
            "limiter_clipped": self.limiter.clipped,
            "state": self._state,
            "gps_jumps": self.safety.gps.jumps,
            "log_dropped": 0 if self.log is None else self.log.dropped,
            "gc_max_ms": round(self.collector.max_ms, 3),
        }

    # -- internals ------------------------------------------------------------------------------------
    def _kidnap_events(self, now: float) -> None:
        """Log the controller's kidnapping state changes (§3.7.2: lost and stopped, restarted from GPS)."""
        loc = getattr(self.controller, "localization", None)
        if loc is None or not hasattr(loc, "lost"):
            return
        lost, restarts = bool(loc.lost), len(loc.restarts)
        was_lost, was_restarts = getattr(self, "_kidnap_state", (False, 0))
        if lost and not was_lost:
            self._event(now, "localization", "kidnapped", False, "GPS persistently rejected: stopped to restart")
        if restarts > was_restarts:
            self._event(now, "localization", "restarted", True, "position from GPS, route rejoined ahead")
        self._kidnap_state = (lost, restarts)

    def _health_events(self, now: float, health: dict) -> None:
        for name, h in health.items():
            if self._health_ok.get(name) != h.ok:
                self._health_ok[name] = h.ok
                self._event(now, name, "ok" if h.ok else "fault", h.ok, h.detail)

    def _event(self, now: float, source: str, event: str, ok: bool, detail: str) -> None:
        (log.info if ok else log.warning)("%s: %s %s", source, event, detail)
        if self.log is not None:
            self.log.write("/health", now, {"t_s": now, "source": source, "event": event, "ok": ok, "detail": detail})


def decision_to_dict(d: Decision) -> dict:
    """``dataclasses.asdict(d)`` without its deep-copy walk (flat fields, a tuple of strings)."""
    return {
        "state": d.state,
        "stop": d.stop,
        "brake": d.brake,
        "speed_cap_m_s": d.speed_cap_m_s,
        "gps_usable": d.gps_usable,
        "reset_motion": d.reset_motion,
        "reasons": list(d.reasons),
    }


def config_from_session(session: dict) -> ChairConfig:
    """The ChairConfig recorded in a log's ``/session``."""
    return from_mapping(ChairConfig, session["config"], where="log /session config")


@dataclass
class ReplayResult:
    """How a controller re-run on a log compares with what was logged."""

    controller: str
    ticks: int
    raw_mismatches: int
    """Ticks whose controller command differs (bit for bit, v, ω and source) from the logged one."""
    sent_mismatches: int
    """Ticks whose limited command differs from the one sent (logged safety decisions re-applied)."""
    max_abs_dv_m_s: float
    max_abs_domega_rad_s: float
    first_mismatch: dict | None
    truncated: bool


def replay(contents, controller: str | None = None, policy: str | None = None) -> ReplayResult:
    """Re-run a controller (default: the logged one) on a log's frames; see :class:`ReplayResult`."""
    from deploy.log import LogError, command_from_dict, frame_from_dict

    session = contents.session
    if session is None:
        raise LogError("log has no /session message: not a wheelnav deploy log")
    config = config_from_session(session)
    choice = config.controller
    if controller is not None:
        choice = dataclasses.replace(choice, name=controller, policy=policy or choice.policy)
    ctl = make_controller(choice)
    start = None if session["start"] is None else Pose2D(**session["start"])
    ctl.reset(route_from_dict(session["route"]), start, float(session["t0_s"]))
    limiter = CommandLimiter(config.limiter)
    frames, ticks = contents.topic("/frame"), contents.topic("/tick")
    raw_bad = sent_bad = 0
    dv = dw = 0.0
    first = None
    n = min(len(frames), len(ticks))
    for i in range(n):
        frame, tick = frame_from_dict(frames[i].data), ticks[i].data
        try:
            raw = ctl.step(frame)
        except Exception:  # as the runtime: a failing controller means stop
            raw = Command.stop("controller_error")
        d = tick["decision"]
        sent = final_command(Decision(**{**d, "reasons": tuple(d["reasons"])}), limiter, raw)
        logged_raw, logged_sent = command_from_dict(tick["raw"]), command_from_dict(tick["sent"])
        dv = max(dv, abs(raw.v_m_s - logged_raw.v_m_s))
        dw = max(dw, abs(raw.omega_rad_s - logged_raw.omega_rad_s))
        if raw != logged_raw:
            raw_bad += 1
        if sent != logged_sent:
            sent_bad += 1
        if first is None and (raw != logged_raw or sent != logged_sent):
            first = {
                "index": i,
                "t_s": frame.t_s,
                "raw": dataclasses.asdict(raw),
                "logged_raw": dataclasses.asdict(logged_raw),
                "sent": dataclasses.asdict(sent),
                "logged_sent": dataclasses.asdict(logged_sent),
            }
    return ReplayResult(choice.name, n, raw_bad, sent_bad, dv, dw, first, contents.truncated)


__all__ = [
    "CONTROLLERS",
    "Clock",
    "Devices",
    "MonotonicClock",
    "ReplayResult",
    "Runtime",
    "SimClock",
    "config_from_session",
    "make_controller",
    "merge_odometry",
    "open_devices",
    "replay",
    "resolve_start",
    "route_from_dict",
]
