"""ClassicalController: the thesis' Acropolis circuit (§B.3) as one object, Frame -> Command at 10 Hz.

Each :meth:`ClassicalController.step`:

1. localisation (§3, App. A): ``predict`` with the frame's odometry (once per new odometry sample),
   ``update_gps`` with the frame's fix when it is a new one (not the one of the last tick);
2. perception (App. C.2, §C.4.6): :class:`classic.perception.curbs.CurbDetector` on a new laser scan, then
   :class:`classic.perception.curb_margins.CurbTracker`. Two
   :class:`classic.perception.hazard_memory.HazardMemory` keep what
   the scan line has passed, in the odometry frame (:attr:`odometry_pose`: the localizer's prediction
   steps alone, which no GPS correction moves): the drops (:attr:`drops`, :meth:`drop_hazards`: a hole
   under the scan line still bounds the speed; forgotten once the chair is ``drop_memory_travel_m`` from
   where it last saw it, never by time alone; sidewalk-edge drops also after ``edge_memory_s``, or they
   hold a chair standing beside a curb in the obstacle reflex) and the raised obstacles' hit points
   (:attr:`obstacles`, :meth:`obstacle_hazards`, ``obstacle_memory``: for the swept guard alone, so that
   a turn in place is checked against the tree beside the seat that the scan no longer sees). The
   :class:`classic.perception.curb_margins.FrontalDropDetector` follows the ground fit against the odometry: a drop
   ahead spanning the scan (an outer corner's curb) becomes a hazard across the corridor
   (:attr:`frontal`), nearer where its edge line (:attr:`frontal_edge`, fitted to the remembered edge
   points: classic.perception.frontal_edge) crosses the corridor, whose points also go to the swept guard; the scan
   is read as :func:`classic.perception.curb_margins.frontal_view`. A missing or
   stale scan (older than ``laser_max_age_s``) stops the chair: no curb detection without it;
3. PlanAlgo (§C.4.3): a non-edge obstacle in the corridor asks :func:`classic.navigation.planner.avoid_far_obstacle`
   for a detour (``detour``); a :class:`~classic.navigation.planner.Blocked` with no room stops the navigator.
   Planner trouble (a :class:`~classic.errors.WheelnavError` from the planner or the new list) never
   leaves step(): the route is kept (no detour, the obstacle reflex of the arbiter still stops the chair
   short of the obstacle, as in the thesis' reactive mode), a warning is logged and
   :attr:`ClassicalController.plan_fault` says why (``plan_faults`` counts the ticks);
4. NavPointToPoint (§C.4) gives the autonomy command (every tick, in every mode: the blend and
   residual policies read :attr:`autonomy_command`); optional wall alignment (§C.4.7, ``wall_follow``)
   takes its yaw rate when a wall bounds one side;
5. Joymanuel (:func:`classic.arbitration.arbiter.arbitrate`) with the joystick and the estop input.

§C.3 in the semi-autonomous mode: while the stick is deflected the user drives; on release the
navigator rejoins the list at the nearest point ahead (``rejoin`` with the distance the odometry
measured during the excursion); an excursion shorter than ``touch_m`` is a "touch" and advances the
list by 3 points (NavConf.advance_points). In the autonomous mode a touch (stick leaving neutral)
advances 3 points and the stick never drives.

The path (``path``): ``plan`` transposes the route onto the sidewalk with
:func:`classic.navigation.planner.plan_route` (PlanConf side / offset); ``route`` takes the route as the path
already on the sidewalk and only densifies it at ``PlanConf.spacing_m``. Frame: ENU metres about the
route's datum (``route.frame``). Deterministic: no randomness (the wall fit is seeded by its conf).
"""

from __future__ import annotations

import collections
import logging
import math
from typing import NamedTuple

import numpy as np

from classic.arbitration.arbiter import Decision, arbitrate, in_corridor, stop_distance_m
from classic.controller_conf import ControllerConf
from classic.errors import WheelnavError
from classic.localization import make_localizer
from classic.navigation.navigator import NavPointToPoint
from classic.navigation.planner import Blocked, avoid_far_obstacle, plan_route
from classic.navigation.route import Route
from classic.navigation.wall import WallError, fit_wall, wall_command
from classic.perception.curb_margins import CurbTracker, FrontalDrop, FrontalDropDetector, frontal_view
from classic.perception.curbs import CurbDetector, CurbObservation
from classic.perception.frontal_edge import EdgeLine, edge_hazards, fit_edge_line, frontal_hazard
from classic.perception.hazard_memory import HazardMemory, MemoryConf
from classic.types import Command, Estimate, Frame, GpsFix, Hazard, Pose2D, wrap_angle

log = logging.getLogger(__name__)


class ControllerError(WheelnavError):
    """The controller was used out of order (step before reset) or given unusable input."""


class ControllerStatus(NamedTuple):
    """:attr:`ClassicalController.status`: the last tick's decision and trouble."""

    active: str | None
    """The arbiter priority that decided (classic.arbitration.arbiter.Decision.active), None before the first tick."""
    nav_index: int
    blocked: str | None
    """Why PlanAlgo found no way past an obstacle (the navigator stops), None when it did not."""
    plan_fault: str | None
    """Why the detour planning failed this tick (the route was kept), None when it did not."""
    plan_faults: int
    remembered_drops: int
    frontal_drop: bool
    remembered_obstacles: int = 0
    """Raised-obstacle points in the memory (``obstacle_memory``)."""


class Tick(NamedTuple):
    """One entry of :attr:`ClassicalController.history`."""

    t_s: float
    x_m: float
    y_m: float
    theta_rad: float
    v_m_s: float
    omega_rad_s: float
    active: str
    nav_index: int
    mrdd_m: float | None
    mrdg_m: float | None


def _compose(odo: tuple[float, float, float], before: Pose2D, after: Pose2D) -> tuple[float, float, float]:
    """``odo`` moved by the body-frame motion from ``before`` to ``after`` (one prediction step of the
    localizer: its calibrated odometry model, no GPS correction)."""
    c, s = math.cos(before.theta_rad), math.sin(before.theta_rad)
    dx, dy = after.x_m - before.x_m, after.y_m - before.y_m
    fx, fy = c * dx + s * dy, -s * dx + c * dy  # the step in the body frame of ``before``
    x, y, th = odo
    co, so = math.cos(th), math.sin(th)
    return (x + co * fx - so * fy, y + so * fx + co * fy, wrap_angle(th + after.theta_rad - before.theta_rad))


def _fix_key(fix: GpsFix | None):
    return None if fix is None else (fix.t_s, fix.utc_s, fix.lat_deg, fix.lon_deg)


class ClassicalController:
    """The classical stack: ``reset(route, start)`` then ``step(frame) -> Command`` every 10 Hz tick."""

    def __init__(self, conf: ControllerConf | None = None):
        self.conf = conf or ControllerConf()
        self.detector = CurbDetector(self.conf.scanner, self.conf.curb)
        self.tracker = CurbTracker(self.conf.scanner, self.conf.curb)
        self.frontal_detector = FrontalDropDetector(self.conf.scanner, self.conf.curb)
        self.nav = NavPointToPoint(self.conf.nav)
        self.localizer = None
        self.route: Route | None = None
        self.history: collections.deque[Tick] = collections.deque(maxlen=self.conf.history_len)
        c = self.conf
        self.drops = HazardMemory(
            MemoryConf(
                travel_m=c.drop_memory_travel_m,
                range_m=c.drop_memory_m,
                edge_max_age_s=c.edge_memory_s,
                cell_m=c.drop_cell_m,
                max_points=c.drop_memory_max,
            )
        )
        """The remembered drops (module docstring), odometry frame."""
        self.obstacles = HazardMemory(
            MemoryConf(
                travel_m=c.obstacle_memory_travel_m,
                range_m=c.obstacle_memory_m,
                max_age_s=c.obstacle_memory_s,
                edge_max_age_s=c.obstacle_memory_s,
            )
        )
        """The remembered raised-obstacle points (``obstacle_memory``), odometry frame."""
        self.guard_hazards: tuple[Hazard, ...] = ()
        """This tick's :meth:`obstacle_hazards`: what step() gave the swept guard beside the scan's."""
        self._ready = False

    # ------------------------------------------------------------------ setup
    def path_points(self, route: Route) -> np.ndarray:
        """The point list (M, 2) ENU m the navigator follows (``conf.path``)."""
        if self.conf.path == "plan":
            return plan_route(route, conf=self.conf.plan)
        return route.densify(self.conf.plan.spacing_m)

    def reset(self, route: Route, start: Pose2D, t_s: float = 0.0) -> None:
        """New episode: the route (its datum is the ENU origin) and the chair's known start pose."""
        self.route = route
        self.localizer = make_localizer(self.conf.localizer, route.frame)
        self.localizer.reset(start, t_s)
        self.nav = NavPointToPoint(self.conf.nav)
        self.nav.set_points(self.path_points(route), reset_speeds=True)
        self.tracker.reset()
        self.frontal_detector.reset()
        self.frontal: FrontalDrop = self.frontal_detector.state
        self.frontal_edge: EdgeLine | None = None
        self._scan_travel_m = 0.0
        self._scan_turn_rad = 0.0
        self.history.clear()
        self._t0 = float(t_s)
        self._last_odo_t: float | None = None
        self._last_fix = None
        self._fixes = 0
        self._last_scan_t: float | None = None
        self._odo = (float(start.x_m), float(start.y_m), float(start.theta_rad))  # dead-reckoned pose
        self.drops.reset()
        self.obstacles.reset()
        self.guard_hazards = ()
        self._stick_on = False
        self._excursion_m = 0.0
        self.estimate: Estimate = self.localizer.estimate()
        self.curb: CurbObservation | None = None
        self.margins: tuple[float | None, float | None] = (None, None)
        self.decision: Decision | None = None
        self.autonomy_command: Command = Command.stop("navigator")
        self.blocked: Blocked | None = None
        self.plan_fault: str | None = None
        """Why the detour planning failed this tick (the route was kept), None when it did not."""
        self.plan_faults = 0
        """Ticks of this episode on which the detour planning failed."""
        self._ready = True

    # ------------------------------------------------------------------ properties for plots / obs
    @property
    def active(self) -> str | None:
        """The priority that decided the last command (see classic.arbitration.arbiter)."""
        return None if self.decision is None else self.decision.active

    @property
    def nav_index(self) -> int:
        return self.nav.current_index

    @property
    def pose(self) -> Pose2D:
        return self.estimate.pose

    @property
    def odometry_pose(self) -> Pose2D:
        """The localizer's prediction steps alone chained from the start pose (m, rad; the frame of the
        remembered drops: no GPS correction moves it)."""
        return Pose2D(*self._odo)

    @property
    def remembered_drops(self) -> np.ndarray:
        """(N, 2) ENU m: the remembered drop points (kept in the odometry frame) seen in the world frame of
        the current estimate (a new array; module docstring)."""
        bx, by = self.drops.body(self.odometry_pose)
        p = self.pose
        c, s = math.cos(p.theta_rad), math.sin(p.theta_rad)
        return np.column_stack([p.x_m + c * bx - s * by, p.y_m + s * bx + c * by])

    @property
    def status(self) -> ControllerStatus:
        """What the last tick decided and any trouble (for logs and the operator display)."""
        if not self._ready:
            raise ControllerError("status before reset()")
        blocked = None if self.blocked is None else self.blocked.reason
        return ControllerStatus(
            self.active,
            self.nav_index,
            blocked,
            self.plan_fault,
            self.plan_faults,
            len(self.drops),
            bool(self.frontal.active),
            len(self.obstacles),
        )

    # ------------------------------------------------------------------ the tick
    def step(self, frame: Frame) -> Command:
        """One 10 Hz tick: Frame in, Command out (module docstring for the order of the stages)."""
        if not self._ready:
            raise ControllerError("step() before reset()")
        c = self.conf
        odo = frame.odometry
        if odo is not None and (self._last_odo_t is None or odo.t_s > self._last_odo_t):
            before = self.localizer.estimate().pose
            self.localizer.predict(odo)
            self._last_odo_t = odo.t_s
            self._odo = _compose(self._odo, before, self.localizer.estimate().pose)
            self._scan_travel_m += abs(odo.v_m_s) * odo.dt_s
            self._scan_turn_rad += odo.omega_rad_s * odo.dt_s
            if self._stick_on:
                self._excursion_m += abs(odo.v_m_s) * odo.dt_s
        key = _fix_key(frame.gps)
        if key is not None and key != self._last_fix:
            self._last_fix = key
            if self.localizer.update_gps(frame.gps):
                self._fixes += 1
        self.estimate = self.localizer.estimate()
        pose = self.estimate.pose
        laser_ok = self._perceive(frame, pose)
        self._joystick_events(frame, pose)
        self.autonomy_command = self._autonomy(frame.t_s, pose)
        edge = self.frontal_edge if self.frontal.active else None
        self.guard_hazards = (*self.obstacle_hazards(), *edge_hazards(edge, self.odometry_pose))
        self.decision = arbitrate(
            c.mode,
            frame.joystick,
            self.autonomy_command,
            self.curb,
            c.arbiter,
            c.curb,
            c.scanner,
            estop=frame.estop,
            extra_hazards=self.drop_hazards(ahead_only=False),
            guard_hazards=self.guard_hazards,
            laser_ok=laser_ok,
        )
        cmd = self.decision.command
        self.history.append(
            Tick(
                frame.t_s,
                pose.x_m,
                pose.y_m,
                pose.theta_rad,
                cmd.v_m_s,
                cmd.omega_rad_s,
                self.decision.active,
                self.nav_index,
                *self.margins,
            )
        )
        return cmd

    # ------------------------------------------------------------------ stages
    def _perceive(self, frame: Frame, pose: Pose2D) -> bool:
        """Curb detection on a new scan; False when the scan is missing or stale."""
        scan = frame.laser
        if scan is None or frame.t_s - scan.t_s > self.conf.laser_max_age_s:
            self.curb, self.margins = None, (None, None)
            return False
        if self._last_scan_t is None or scan.t_s != self._last_scan_t:
            self._last_scan_t = scan.t_s
            self._scan = scan
            raw = self.detector.detect(scan)
            self.frontal = self.frontal_detector.update(raw.ground, self._scan_travel_m, self._scan_turn_rad)
            self._scan_travel_m = self._scan_turn_rad = 0.0
            self._track_frontal_edge(Pose2D(*self._odo))
            if self.frontal.active:
                obs = frontal_view(raw, self.frontal, self.conf.curb)  # the tracker keeps its last values
            else:
                obs = self.tracker.update(raw)
            self.curb, self.margins = obs, (obs.mrdd_m, obs.mrdg_m)
            self._remember(obs, scan, Pose2D(*self._odo), scan.t_s)
        return True

    def _track_frontal_edge(self, pose: Pose2D) -> None:
        """Fit the frontal drop's edge line when it is detected, forget it when the hold ends
        (classic.perception.frontal_edge; ``pose``: the odometry pose of the scan)."""
        if self.frontal.active and self.frontal_edge is None:
            self.frontal_edge = fit_edge_line(
                pose, self.frontal.distance_m, self.drops.xy[self.drops.edge], self.conf.frontal_edge
            )
            log.debug("frontal edge line: %s", "fitted" if self.frontal_edge.fitted else "square")
        elif not self.frontal.active:
            self.frontal_edge = None

    def _remember(self, obs: CurbObservation, scan, pose: Pose2D, t_s: float) -> None:
        """Add the scan's drop points and (``obstacle_memory``) its raised obstacles' hit points to the
        memories (odometry frame: ``pose`` is :attr:`odometry_pose`)."""
        drops = [
            (o.x_m, y, o.edge, o.drop_side) for o in obs.negative for y in (o.lateral_min_m, o.y_m, o.lateral_max_m)
        ]
        d = np.asarray(drops, dtype=float).reshape(-1, 4)
        self.drops.update(d[:, :2], d[:, 2] > 0.5, pose, t_s, drop_side=d[:, 3])
        if not self.conf.obstacle_memory:
            return
        pts = [self._hit_points(scan, o) for o in obs.positive]
        edge = [np.full(len(p), o.edge) for p, o in zip(pts, obs.positive, strict=True)]
        self.obstacles.update(
            np.vstack([np.empty((0, 2)), *pts]), np.concatenate([np.empty(0, bool), *edge]), pose, t_s
        )

    def _hit_points(self, scan, o) -> np.ndarray:
        """Body-frame (x, y) m of the beams of obstacle ``o`` that returned from within the laser's range."""
        idx = np.arange(o.first_beam, min(o.last_beam + 1, len(scan.ranges_m)))
        idx = idx[np.isfinite(scan.ranges_m[idx]) & (scan.ranges_m[idx] < scan.max_range_m)]
        return self.conf.scanner.points_body(scan.angles_rad[idx], scan.ranges_m[idx])[:, :2]

    def _frontal_x(self) -> float:
        """Upper bound (m) of the distance ahead to the frontal drop, less the travel since its scan."""
        return max(self.frontal.distance_m - self._scan_travel_m, 1e-3)

    def drop_hazards(self, ahead_only: bool = True) -> tuple[Hazard, ...]:
        """The drop hazards beside the current scan's, seen from the chair now: a frontal drop across the
        corridor (lateral extent: the chair's half-width plus the arbiter's corridor margin, first), then
        each remembered drop point within ``drop_memory_m`` as a point hazard (body frame, m; edge=True, with
        the side of its lower level, HazardMemory.drop_sides):
        only those ahead of the axle with ``ahead_only`` (the default, the observation's meaning), every
        one without it (what step() gives the arbiter: its swept guard also needs the drops beside and
        behind the chair, for a drive wheel and for reversing)."""
        out = []
        if self.frontal.active and self.curb is not None:
            half = self.conf.scanner.half_width_m + self.conf.arbiter.corridor_margin_m
            out.append(frontal_hazard(self._frontal_x(), self.frontal_edge, self.odometry_pose, half))
        memory = self.drops.hazards(self.odometry_pose, self.conf.drop_memory_m, "negative", ahead_only, True, True)
        return (*out, *memory)

    def obstacle_hazards(self) -> tuple[Hazard, ...]:
        """Each remembered raised-obstacle point within ``obstacle_memory_m``, seen from the chair now, as
        a point hazard (body frame, m; the swept guard's alone: step() gives the reflexes the scan's)."""
        return self.obstacles.hazards(self.odometry_pose, self.conf.obstacle_memory_m, "positive")

    def _joystick_events(self, frame: Frame, pose: Pose2D) -> None:
        """§C.3: a touch advances 3 points; the end of a semi-autonomous excursion rejoins ahead."""
        mode = self.conf.mode
        on = frame.joystick is not None and not frame.joystick.is_neutral(self.conf.arbiter.deadband)
        if on and not self._stick_on:
            self._excursion_m = 0.0
            if mode == "autonomous":
                log.info("joystick touch: advance %d points", self.conf.nav.advance_points)
                self.nav.advance()
        elif self._stick_on and not on and mode == "semi_autonomous":
            before = self.nav_index
            if self._excursion_m < self.conf.touch_m:
                self.nav.advance()
            self.nav.rejoin(pose, travelled_m=self._excursion_m)
            log.info("stick released after %.2f m: point %d -> %d", self._excursion_m, before, self.nav_index)
        self._stick_on = on

    def _autonomy(self, t_s: float, pose: Pose2D) -> Command:
        """What the navigator alone would command now (PlanAlgo detour, NavPointToPoint, wall)."""
        c = self.conf
        if c.mode == "autonomous" and self._fixes == 0 and t_s - self._t0 < c.wait_first_fix_s:
            return Command.stop("wait_fix")
        self.blocked = None
        fault, self.plan_fault = self.plan_fault, None
        if c.detour and self.curb is not None:
            try:
                self._plan_detour(pose)
            except WheelnavError as e:  # never crash the chair on planner trouble: keep the route
                self.plan_fault = f"{type(e).__name__}: {e}"
                self.plan_faults += 1
                if fault is None:  # once per run of failing ticks, not at 10 Hz
                    log.warning(
                        "detour planning failed, keeping the route (reactive reflexes only): %s", self.plan_fault
                    )
        if self.frontal.active and self._frontal_x() <= stop_distance_m(c.arbiter) + 0.05:
            self.nav.take_corner(pose)  # held short of an outer corner's edge: the corner is here
        cmd = self.nav.step(pose, t_s)
        if self.blocked is not None:
            return Command.stop("blocked")
        if c.wall_follow and self.curb is not None:
            wall = self._wall_command(cmd)
            if wall is not None:
                cmd = Command(min(cmd.v_m_s, wall.v_m_s), wall.omega_rad_s, "wall")
        return cmd

    def _plan_detour(self, pose: Pose2D) -> None:
        obs, c = self.curb, self.conf
        cs, sn = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        for o in (*obs.positive, *obs.negative):
            h = Hazard(o.kind, o.x_m, o.y_m, o.lateral_min_m, o.lateral_max_m, o.edge)
            if o.edge or not in_corridor(h, c.scanner, c.arbiter):
                continue
            yc = 0.5 * (o.lateral_min_m + o.lateral_max_m)
            radius = 0.5 * (o.lateral_max_m - o.lateral_min_m)
            xy = (pose.x_m + cs * o.x_m - sn * yc, pose.y_m + sn * o.x_m + cs * yc)
            right = -obs.den1.y_m if obs.den1.y_m is not None else math.inf
            left = obs.den2.y_m if obs.den2.y_m is not None else math.inf
            plan = avoid_far_obstacle(
                self.nav.points, self.nav.current_index, xy, radius, right, left, c.scanner.half_width_m, c.plan
            )
            if isinstance(plan, Blocked):
                if plan.reason.startswith("no room"):
                    self.blocked = plan
                continue  # too close to plan: the reactive reflex handles it
            if plan.side != "none":
                self.nav.set_points(plan.points, start_index=plan.first_index)

    def _wall_command(self, nav_cmd: Command) -> Command | None:
        """§C.4.7: the wall command when a wall (a rising edge) bounds a side of the scan."""
        obs, c = self.curb, self.conf
        walls = [o for o in obs.positive if o.edge]
        if not walls:
            return None
        wall = max(walls, key=lambda o: o.last_beam - o.first_beam)
        pts = self._hit_points(self._scan, wall)
        if len(pts) < c.wall.fit_min_points:
            return None
        try:
            fit = fit_wall(pts, c.wall)
        except WallError:
            return None
        return wall_command(fit, c.wall, v_nominal_m_s=max(nav_cmd.v_m_s, 0.0))


__all__ = ["ClassicalController", "ControllerConf", "ControllerError", "ControllerStatus", "Tick"]
