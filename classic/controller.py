"""ClassicalController: the thesis' Acropolis circuit (§B.3) as one object, Frame -> Command at 10 Hz.

A tick is one pass through four stages, each owning its state and tested alone:

1. localisation (§3, App. A; :class:`classic.localization.stage.Localization`): ``predict`` with the frame's
   new odometry, ``update_gps`` with its new fix; the estimate, and the odometry pose the memories live in;
2. perception (App. C.2, §C.4.6; :class:`classic.perception.stage.Perception`): the curb and obstacle
   detector on a new scan, the Den1/Den2 tracker, the frontal drop and its edge line, the memories of drops
   and obstacle points; a missing or stale scan (older than ``laser_max_age_s``) stops the chair;
3. navigation and planning (§C.3-C.4, §C.4.7; :class:`classic.navigation.stage.Navigation`): the joystick's
   touch / rejoin events, PlanAlgo's detours, NavPointToPoint and the optional wall alignment give the
   autonomy command (every tick, in every mode: the blend and residual policies read
   :attr:`ClassicalController.autonomy_command`);
4. arbitration (Joymanuel, §B.4-B.5; :func:`classic.arbitration.arbiter.arbitrate`): the joystick, the estop,
   the reflexes on what perception saw and remembers, the swept-footprint guard -> the command.

Frame: ENU metres about the route's datum (``route.frame``). Deterministic: no randomness (the wall fit is
seeded by its conf).
"""

from __future__ import annotations

import collections
import logging
import math
from typing import NamedTuple

import numpy as np

from classic.arbitration.arbiter import Decision, arbitrate
from classic.arbitration.footprint import footprint_boxes, reach_radius_m
from classic.controller_conf import ControllerConf
from classic.errors import WheelnavError
from classic.localization.stage import Localization
from classic.navigation.route import Route
from classic.navigation.stage import Navigation
from classic.perception.curbs import CurbObservation
from classic.perception.stage import Perception
from classic.types import Command, Estimate, Frame, HazardSet, Pose2D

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


class ClassicalController:
    """The classical stack: ``reset(route, start)`` then ``step(frame) -> Command`` every 10 Hz tick."""

    def __init__(self, conf: ControllerConf | None = None):
        self.conf = conf or ControllerConf()
        self.perception = Perception(self.conf)
        self.localization = Localization(
            self.conf.localizer,
            self.conf.kidnap,
            self.conf.sidewalk_landmark,
            self.perception.frontal_detector.look_ahead_m,
        )
        self.navigation = Navigation(self.conf)
        self.route: Route | None = None
        self.history: collections.deque[Tick] = collections.deque(maxlen=self.conf.history_len)
        self.guard_hazards: HazardSet = HazardSet.points(False, (), (), False, ())
        """This tick's :meth:`Perception.guard_hazards`: what the swept guard was given beside the scan's."""
        self.arbiter_drops: HazardSet = HazardSet.points(True, (), (), True, ())
        """This tick's :meth:`Perception.drop_hazards` (all, not only ahead): what the arbiter was given
        (the shared-control contract's shield and observation reuse them)."""
        self.autonomy_command: Command = Command.stop("navigator")
        self.decision: Decision | None = None
        self._ready = False
        self._turn_reach_m = reach_radius_m(footprint_boxes(self.conf.arbiter)[0])
        """The farthest point of the footprint from the axle (m): what a turn on the spot sweeps."""

    @property
    def beside_seen(self) -> bool:
        """Has the scan line passed over all the ground a turn on the spot sweeps since the start?
        (:meth:`Perception.beside_seen` at the footprint's reach; the arbiter's ``beside_seen``.)"""
        return self.perception.beside_seen(self._turn_reach_m)

    def path_points(self, route: Route) -> np.ndarray:
        """The point list (M, 2) ENU m the navigator follows (``conf.path``)."""
        return self.navigation.path_points(route)

    def reset(self, route: Route, start: Pose2D | None, t_s: float = 0.0) -> None:
        """New episode: the route (its datum is the ENU origin) and the chair's known start pose; None
        (§B.3 step 2): the chair stays stopped until the first fix taken at rest places it, headed along
        the route's nearest segment there, and the navigator starts from the nearest point ahead."""
        self.route = route
        self.navigation.reset(route, t_s)
        if start is None:
            pts = self.navigation.nav.points
            start = Pose2D(float(pts[0][0]), float(pts[0][1]), math.atan2(*(pts[1] - pts[0])[::-1]))
            self.localization.reset(route.frame, start, t_s, start_known=False, path_xy=self.navigation.nav.points)
        else:
            self.localization.reset(route.frame, start, t_s, path_xy=self.navigation.nav.points)
        self.perception.reset()
        self.history.clear()
        self.guard_hazards = HazardSet.points(False, (), (), False, ())
        self.arbiter_drops = HazardSet.points(True, (), (), True, ())
        self.decision = None
        self.autonomy_command = Command.stop("navigator")
        self._ready = True

    # ------------------------------------------------------------------ the tick
    def step(self, frame: Frame) -> Command:
        """One 10 Hz tick: Frame in, Command out, through the four stages (module docstring)."""
        if not self._ready:
            raise ControllerError("step() before reset()")
        c = self.conf
        odometry = self.localization.update(frame)
        if self.localization.restart_due(frame.t_s):
            self._restart_after_kidnap(frame.t_s)
        pose, odo_pose = self.estimate.pose, self.localization.odometry_pose
        laser_ok = self.perception.update(frame, odometry, odo_pose)
        if laser_ok and self.localization.landmark is not None:
            self._sidewalk_landmark(self.perception.curb)
            pose = self.estimate.pose
        if self.localization.lost:  # §3.7.2 carried off, or §B.3 the start not yet placed: stopped, and no
            # planning on a pose that is not known (the navigator rejoins the route after the restart)
            self.autonomy_command = Command.stop("kidnapped" if self.localization.start_known else "locating")
        else:
            self.autonomy_command = self.navigation.update(
                frame, odometry, pose, self.perception, self.localization.fixes
            )
        self.guard_hazards = self.perception.guard_hazards(odo_pose)
        self.arbiter_drops = self.perception.drop_hazards(odo_pose, ahead_only=False)
        self.decision = arbitrate(
            c.mode,
            frame.joystick,
            self.autonomy_command,
            self.perception.curb,
            c.arbiter,
            c.curb,
            c.scanner,
            estop=frame.estop,
            extra_hazards=self.arbiter_drops,
            guard_hazards=self.guard_hazards,
            laser_ok=laser_ok,
            beside_seen=self.beside_seen,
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

    def _sidewalk_landmark(self, curb: CurbObservation) -> None:
        """The scan's measured sidewalk edges (Den1 right, Den2 left) to the localiser (the sidewalk as a
        landmark); an edge the detector did not measure (estimated, carried) is unknown and not given."""
        den = {"right": curb.den1, "left": curb.den2}
        self.localization.update_sidewalk(
            curb.t_s, {side: d.y_m if d.source == "measured" else None for side, d in den.items()}
        )

    def _restart_after_kidnap(self, t_s: float) -> None:
        """§3.7.2: the position from GPS, the heading from the route's bearing there, fresh memories (they
        were kept about the pose before the transport), the navigator at the nearest point ahead."""
        jump_m, start = self.localization.watch.jump_m, not self.localization.start_known
        if not self.localization.restart(t_s, self.navigation.bearing_near):
            return
        self.perception.reset()
        before = self.nav_index
        self.navigation.rejoin(self.estimate.pose, None if start else self.conf.kidnap.rejoin_factor * jump_m)
        if start:
            p = self.estimate.pose
            log.info(
                "start pose from the first fix: (%.1f, %.1f) m, heading %.0f deg",
                p.x_m,
                p.y_m,
                math.degrees(p.theta_rad),
            )
        else:
            log.warning("restarted after a transport of ~%.0f m: point %d -> %d", jump_m, before, self.nav_index)

    # ------------------------------------------------------------------ what the tick left, for plots / obs
    @property
    def estimate(self) -> Estimate:
        """The localisation stage's estimate after the last tick."""
        return self.localization.estimate

    @property
    def pose(self) -> Pose2D:
        return self.estimate.pose

    @property
    def odometry_pose(self) -> Pose2D:
        """The localizer's prediction steps alone chained from the start pose (m, rad; the frame of the
        remembered drops: no GPS correction moves it)."""
        return self.localization.odometry_pose

    @property
    def curb(self) -> CurbObservation | None:
        """The last scan's curb observation (None while the scan is missing or stale)."""
        return self.perception.curb

    @property
    def margins(self) -> tuple[float | None, float | None]:
        """(MRDD, MRDG) m of :attr:`curb`."""
        return self.perception.margins

    @property
    def active(self) -> str | None:
        """The priority that decided the last command (see classic.arbitration.arbiter)."""
        return None if self.decision is None else self.decision.active

    @property
    def nav_index(self) -> int:
        return self.navigation.index

    def drop_hazards(self, ahead_only: bool = True) -> HazardSet:
        """The drop hazards seen from the chair now (:meth:`Perception.drop_hazards`; the observation's
        view, ahead of the axle only, by default)."""
        return self.perception.drop_hazards(self.odometry_pose, ahead_only)

    @property
    def remembered_drops(self) -> np.ndarray:
        """(N, 2) ENU m: the remembered drop points (kept in the odometry frame) seen in the world frame of
        the current estimate (a new array)."""
        bx, by = self.perception.drops.body(self.odometry_pose)
        p = self.pose
        c, s = math.cos(p.theta_rad), math.sin(p.theta_rad)
        return np.column_stack([p.x_m + c * bx - s * by, p.y_m + s * bx + c * by])

    @property
    def status(self) -> ControllerStatus:
        """What the last tick decided and any trouble (for logs and the operator display)."""
        if not self._ready:
            raise ControllerError("status before reset()")
        nav = self.navigation
        blocked = None if nav.blocked is None else nav.blocked.reason
        return ControllerStatus(
            self.active,
            self.nav_index,
            blocked,
            nav.plan_fault,
            nav.plan_faults,
            len(self.perception.drops),
            bool(self.perception.frontal.active),
            len(self.perception.obstacles),
        )


__all__ = ["ClassicalController", "ControllerError", "ControllerStatus", "Tick"]
