"""The navigation stage of a tick (§C.3, §C.4): what the autonomy would command, whoever drives.

:class:`Navigation` owns :class:`classic.navigation.navigator.NavPointToPoint` and its point list, and each
tick:

1. §C.3, the joystick's events: in the semi-autonomous mode, while the stick is deflected the user drives; on
   release the navigator rejoins the list at the nearest point ahead (``rejoin`` with the distance the
   odometry measured during the excursion); an excursion shorter than ``touch_m`` is a "touch" and advances
   the list by 3 points (NavConf.advance_points). In the autonomous mode a touch (stick leaving neutral)
   advances 3 points and the stick never drives;
2. PlanAlgo (§C.4.3): a non-edge obstacle in the corridor asks :func:`classic.navigation.planner.avoid_far_obstacle`
   for a detour (``detour``); a :class:`~classic.navigation.planner.Blocked` with no room stops the navigator.
   Planner trouble (a :class:`~classic.errors.WheelnavError` from the planner or the new list) never leaves
   the tick: the route is kept (no detour, the arbiter's obstacle reflex still stops the chair short of the
   obstacle, as in the thesis' reactive mode), a warning is logged and :attr:`Navigation.plan_fault` says why
   (:attr:`Navigation.plan_faults` counts the ticks);
3. NavPointToPoint (§C.4) gives the autonomy command (every tick, in every mode: the blend and residual
   policies read it); optional wall alignment (§C.4.7, ``wall_follow``) takes its yaw rate when a wall bounds
   one side.

The path: ``plan`` transposes the route onto the sidewalk with :func:`classic.navigation.planner.plan_route`
(PlanConf side / offset); ``route`` takes the route as the path already on the sidewalk and only densifies it at
``PlanConf.spacing_m``. ENU metres about the route's datum; deterministic.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np

from classic.arbitration.arbiter import in_corridor, stop_distance_m
from classic.errors import WheelnavError
from classic.navigation.navigator import NavPointToPoint, path_arclength
from classic.navigation.planner import Blocked, avoid_far_obstacle, plan_route, project_on_path
from classic.navigation.route import Route
from classic.navigation.wall import WallError, fit_wall, wall_command
from classic.perception.stage import Perception
from classic.types import Command, Frame, Hazard, Odometry, Pose2D

if TYPE_CHECKING:  # the controller's conf imports every stage's conf; a type only here
    from classic.controller_conf import ControllerConf

log = logging.getLogger(__name__)


class Navigation:
    """``reset(route, t_s)``, then ``update(...)`` every tick -> the autonomy's command (module docstring)."""

    def __init__(self, conf: ControllerConf):
        self.conf = conf
        self.nav = NavPointToPoint(conf.nav)
        self.blocked: Blocked | None = None
        """Why PlanAlgo found no way past an obstacle this tick (the navigator stops), None when it did not."""
        self.plan_fault: str | None = None
        """Why the detour planning failed this tick (the route was kept), None when it did not."""
        self.plan_faults = 0
        """Ticks of this episode on which the detour planning failed."""

    def path_points(self, route: Route) -> np.ndarray:
        """The point list (M, 2) ENU m the navigator follows (``conf.path``)."""
        if self.conf.path == "plan":
            return plan_route(route, conf=self.conf.plan)
        return route.densify(self.conf.plan.spacing_m)

    def reset(self, route: Route, t_s: float = 0.0) -> None:
        """New episode on ``route``, starting at ``t_s`` (s)."""
        self.nav = NavPointToPoint(self.conf.nav)
        self.nav.set_points(self.path_points(route), reset_speeds=True)
        self._t0 = float(t_s)
        self._stick_on = False
        self._excursion_m = 0.0
        self.blocked = None
        self.plan_fault = None
        self.plan_faults = 0

    @property
    def index(self) -> int:
        """The navigator's current point."""
        return self.nav.current_index

    def bearing_near(self, x_m: float, y_m: float) -> float | None:
        """The direction (rad CCW from east) of the point list's segment nearest (x, y) m; None without one."""
        pts = self.nav.points
        if len(pts) < 2:
            return None
        _, _, k = project_on_path(pts, path_arclength(pts), 0, np.array([x_m, y_m]))
        d = pts[k + 1] - pts[k]
        return math.atan2(d[1], d[0])

    def rejoin(self, pose: Pose2D, within_m: float | None) -> None:
        """After a restart (§3.7.2): the nearest point ahead of ``pose`` within ``within_m`` m along the list
        (None: the navigator's ``rejoin_window_m``)."""
        self.nav.rejoin(pose, travelled_m=within_m)
        self._stick_on = False

    # ------------------------------------------------------------------ the tick
    def update(
        self, frame: Frame, odometry: Odometry | None, pose: Pose2D, perception: Perception, fixes: int
    ) -> Command:
        """The tick's autonomy command from the estimated ``pose``, the tick's new ``odometry`` (None: none),
        what ``perception`` saw and the GPS ``fixes`` accepted so far (the autonomous start waits for one)."""
        if self._stick_on and odometry is not None:
            self._excursion_m += abs(odometry.v_m_s) * odometry.dt_s
        self._joystick_events(frame, pose)
        return self._autonomy(frame.t_s, pose, perception, fixes)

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
            before = self.index
            if self._excursion_m < self.conf.touch_m:
                self.nav.advance()
            self.nav.rejoin(pose, travelled_m=self._excursion_m)
            log.info("stick released after %.2f m: point %d -> %d", self._excursion_m, before, self.index)
        self._stick_on = on

    def _autonomy(self, t_s: float, pose: Pose2D, perception: Perception, fixes: int) -> Command:
        """What the navigator alone would command now (PlanAlgo detour, NavPointToPoint, wall)."""
        c = self.conf
        if c.mode == "autonomous" and fixes == 0 and t_s - self._t0 < c.wait_first_fix_s:
            return Command.stop("wait_fix")
        self.blocked = None
        fault, self.plan_fault = self.plan_fault, None
        if c.detour and perception.curb is not None:
            try:
                self._plan_detour(pose, perception)
            except WheelnavError as e:  # never crash the chair on planner trouble: keep the route
                self.plan_fault = f"{type(e).__name__}: {e}"
                self.plan_faults += 1
                if fault is None:  # once per run of failing ticks, not at 10 Hz
                    log.warning(
                        "detour planning failed, keeping the route (reactive reflexes only): %s", self.plan_fault
                    )
        if perception.frontal.active and perception.frontal_x_m <= stop_distance_m(c.arbiter) + 0.05:
            self.nav.take_corner(pose)  # held short of an outer corner's edge: the corner is here
        cmd = self.nav.step(pose, t_s)
        if self.blocked is not None:
            return Command.stop("blocked")
        if c.wall_follow and perception.curb is not None:
            wall = self._wall_command(cmd, perception)
            if wall is not None:
                cmd = Command(min(cmd.v_m_s, wall.v_m_s), wall.omega_rad_s, "wall")
        return cmd

    def _plan_detour(self, pose: Pose2D, perception: Perception) -> None:
        obs, c = perception.curb, self.conf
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
                self.nav.points,
                self.nav.current_index,
                xy,
                radius,
                right,
                left,
                c.scanner.half_width_m,
                c.plan,
                chair_xy=(pose.x_m, pose.y_m),
            )
            if isinstance(plan, Blocked):
                if plan.reason.startswith("no room"):
                    self.blocked = plan
                continue  # too close to plan: the reactive reflex handles it
            if plan.side != "none":
                self.nav.set_points(plan.points, start_index=plan.first_index)

    def _wall_command(self, nav_cmd: Command, perception: Perception) -> Command | None:
        """§C.4.7: the wall command when a wall (a rising edge) bounds a side of the scan."""
        walls = [o for o in perception.curb.positive if o.edge]
        if not walls:
            return None
        wall = max(walls, key=lambda o: o.last_beam - o.first_beam)
        pts = perception.hit_points(perception.scan, wall)
        if len(pts) < self.conf.wall.fit_min_points:
            return None
        try:
            fit = fit_wall(pts, self.conf.wall)
        except WallError:
            return None
        return wall_command(fit, self.conf.wall, v_nominal_m_s=max(nav_cmd.v_m_s, 0.0))


__all__ = ["Navigation"]
