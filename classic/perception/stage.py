"""The perception stage of a tick (App. C.2, §C.4.6): a new laser scan in, the curb observation and the
hazards the reflexes and the swept guard respect out, with the memories of what the scan line has passed.

:class:`Perception` runs :class:`classic.perception.curbs.CurbDetector` on each new scan, then
:class:`classic.perception.curb_margins.CurbTracker`. Two :class:`classic.perception.hazard_memory.HazardMemory`
keep what the scan line has passed, in the odometry frame (the localisation stage's prediction steps alone,
which no GPS correction moves): the drops (:attr:`Perception.drops`, :meth:`Perception.drop_hazards`: a hole
under the scan line still bounds the speed; forgotten once the chair is ``drop_memory_travel_m`` from where it
last saw it, never by time alone; sidewalk-edge drops also after ``edge_memory_s``, or they hold a chair
standing beside a curb in the obstacle reflex) and the raised obstacles' hit points
(:attr:`Perception.obstacles`, :meth:`Perception.obstacle_hazards`, ``obstacle_memory``: for the swept guard
alone, so that a turn in place is checked against the tree beside the seat that the scan no longer sees).
The :class:`classic.perception.curb_margins.FrontalDropDetector` follows the ground fit against the odometry: a
drop ahead spanning the scan (an outer corner's curb) becomes a hazard across the corridor
(:attr:`Perception.frontal`), nearer where its edge line (:attr:`Perception.frontal_edge`, fitted to the
remembered edge points: :mod:`classic.perception.frontal_edge`) crosses the corridor, whose points also go to
the swept guard; the scan is then read as :func:`classic.perception.curb_margins.frontal_view`. A missing or
stale scan (older than ``laser_max_age_s``) clears the observation: the arbiter stops the chair without it.

Settings: the :class:`classic.controller_conf.ControllerConf` fields ``scanner``, ``curb``, ``arbiter``
(corridor margin), ``frontal_edge``, ``laser_max_age_s`` and the ``*_memory*`` ones. Body frame x forward,
y left (m); deterministic.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from classic.perception.curb_margins import CurbTracker, FrontalDrop, FrontalDropDetector, frontal_view
from classic.perception.curbs import CurbDetector, CurbObservation, Obstacle
from classic.perception.frontal_edge import EdgeLine, edge_hazards, fit_edge_line, frontal_hazard
from classic.perception.hazard_memory import HazardMemory, MemoryConf
from classic.types import Frame, HazardSet, LaserScan, Odometry, Pose2D

if TYPE_CHECKING:  # the controller's conf imports every stage's conf; a type only here
    from classic.controller_conf import ControllerConf

log = logging.getLogger(__name__)


class Perception:
    """``reset()``, then ``update(frame, odometry, odometry_pose)`` every tick (module docstring)."""

    def __init__(self, conf: ControllerConf):
        self.conf = c = conf
        self.detector = CurbDetector(c.scanner, c.curb)
        self.tracker = CurbTracker(c.scanner, c.curb)
        self.frontal_detector = FrontalDropDetector(c.scanner, c.curb)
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
        self.reset()

    def reset(self) -> None:
        """New episode: no scan seen, empty memories."""
        self.tracker.reset()
        self.frontal_detector.reset()
        self.frontal: FrontalDrop = self.frontal_detector.state
        self.frontal_edge: EdgeLine | None = None
        self.drops.reset()
        self.obstacles.reset()
        self.curb: CurbObservation | None = None
        """The last scan's observation; None while the scan is missing or stale."""
        self.margins: tuple[float | None, float | None] = (None, None)
        """(MRDD, MRDG) m of :attr:`curb`, (None, None) without one."""
        self.scan: LaserScan | None = None
        """The last scan analysed."""
        self.laser_ok = False
        self._last_scan_t: float | None = None
        self._scan_travel_m = 0.0
        self._scan_advance_m = 0.0  # signed (forward +)
        self._scan_turn_rad = 0.0
        self.forward_m = 0.0
        """Distance driven forward since the reset (m): the scan line has swept the ground that far
        behind where it meets the ground."""

    def beside_seen(self, reach_m: float) -> bool:
        """Has the scan line passed over the ground within ``reach_m`` of the axle, so that the drop
        memory knows the edges a turn on the spot could sweep? (Driven forward at least the look-ahead
        plus ``reach_m`` since the reset.)"""
        return self.forward_m >= self.frontal_detector.look_ahead_m + reach_m

    # ------------------------------------------------------------------ the tick
    def update(self, frame: Frame, odometry: Odometry | None, odometry_pose: Pose2D) -> bool:
        """Integrate the tick's new odometry sample (None: none), analyse the frame's scan if it is new;
        returns (and keeps in :attr:`laser_ok`) False when the scan is missing or stale."""
        if odometry is not None:
            self.forward_m += max(odometry.v_m_s, 0.0) * odometry.dt_s
            self._scan_travel_m += abs(odometry.v_m_s) * odometry.dt_s
            self._scan_advance_m += odometry.v_m_s * odometry.dt_s
            self._scan_turn_rad += odometry.omega_rad_s * odometry.dt_s
        scan = frame.laser
        if scan is None or frame.t_s - scan.t_s > self.conf.laser_max_age_s:
            self.curb, self.margins = None, (None, None)
            self.laser_ok = False
            return False
        if self._last_scan_t is None or scan.t_s != self._last_scan_t:
            self._last_scan_t = scan.t_s
            self.scan = scan
            raw = self.detector.detect(scan)
            self.frontal = self.frontal_detector.update(
                raw.ground, self._scan_travel_m, self._scan_turn_rad, self._scan_advance_m
            )
            self._scan_travel_m = self._scan_turn_rad = self._scan_advance_m = 0.0
            self.track_frontal_edge(odometry_pose)
            if self.frontal.active:
                obs = frontal_view(raw, self.frontal, self.conf.curb)  # the tracker keeps its last values
            else:
                obs = self.tracker.update(raw)
            self.curb, self.margins = obs, (obs.mrdd_m, obs.mrdg_m)
            self._remember(obs, scan, odometry_pose, scan.t_s)
        self.laser_ok = True
        return True

    def track_frontal_edge(self, pose: Pose2D) -> None:
        """Fit the frontal drop's edge line when it is detected, forget it when the hold ends
        (classic.perception.frontal_edge; ``pose``: the odometry pose of the scan)."""
        if self.frontal.active and self.frontal_edge is None:
            self.frontal_edge = fit_edge_line(
                pose, self.frontal.distance_m, self.drops.xy[self.drops.edge], self.conf.frontal_edge
            )
            log.debug("frontal edge line: %s", "fitted" if self.frontal_edge.fitted else "square")
        elif not self.frontal.active:
            self.frontal_edge = None

    def _remember(self, obs: CurbObservation, scan: LaserScan, pose: Pose2D, t_s: float) -> None:
        """Add the scan's drop points and (``obstacle_memory``) its raised obstacles' hit points to the
        memories (odometry frame: ``pose`` is the odometry pose)."""
        drops = [
            (o.x_m, y, o.edge, o.drop_side) for o in obs.negative for y in (o.lateral_min_m, o.y_m, o.lateral_max_m)
        ]
        d = np.asarray(drops, dtype=float).reshape(-1, 4)
        self.drops.update(d[:, :2], d[:, 2] > 0.5, pose, t_s, drop_side=d[:, 3])
        if not self.conf.obstacle_memory:
            return
        pts = [self.hit_points(scan, o) for o in obs.positive]
        edge = [np.full(len(p), o.edge) for p, o in zip(pts, obs.positive, strict=True)]
        self.obstacles.update(
            np.vstack([np.empty((0, 2)), *pts]), np.concatenate([np.empty(0, bool), *edge]), pose, t_s
        )

    def hit_points(self, scan: LaserScan, o: Obstacle) -> np.ndarray:
        """Body-frame (x, y) m of the beams of obstacle ``o`` that returned from within the laser's range."""
        idx = np.arange(o.first_beam, min(o.last_beam + 1, len(scan.ranges_m)))
        idx = idx[np.isfinite(scan.ranges_m[idx]) & (scan.ranges_m[idx] < scan.max_range_m)]
        return self.conf.scanner.points_body(scan.angles_rad[idx], scan.ranges_m[idx])[:, :2]

    # ------------------------------------------------------------------ what the reflexes see
    @property
    def frontal_x_m(self) -> float:
        """Upper bound (m) of the distance ahead to the frontal drop, less the travel since its scan."""
        return max(self.frontal.distance_m - self._scan_travel_m, 1e-3)

    def drop_hazards(self, odometry_pose: Pose2D, ahead_only: bool = True) -> HazardSet:
        """The drop hazards beside the current scan's, seen from the chair now: a frontal drop across the
        corridor (lateral extent: the chair's half-width plus the arbiter's corridor margin, first), then
        each remembered drop point within ``drop_memory_m`` as a point hazard (body frame, m; edge=True, with
        the side of its lower level, HazardMemory.drop_sides):
        only those ahead of the axle with ``ahead_only`` (the default, the observation's meaning), every
        one without it (what the arbiter is given: its swept guard also needs the drops beside and
        behind the chair, for a drive wheel and for reversing)."""
        out = []
        if self.frontal.active and self.curb is not None:
            half = self.conf.scanner.half_width_m + self.conf.arbiter.corridor_margin_m
            out.append(frontal_hazard(self.frontal_x_m, self.frontal_edge, odometry_pose, half))
        memory = self.drops.hazards(
            odometry_pose, self.conf.drop_memory_m, "negative", ahead_only=ahead_only, sides=True, edge=True
        )
        return HazardSet.concat(out, memory) if out else memory

    def obstacle_hazards(self, odometry_pose: Pose2D) -> HazardSet:
        """Each remembered raised-obstacle point within ``obstacle_memory_m``, seen from the chair now, as
        a point hazard (body frame, m; the swept guard's alone: the reflexes are given the scan's)."""
        return self.obstacles.hazards(odometry_pose, self.conf.obstacle_memory_m, "positive")

    def guard_hazards(self, odometry_pose: Pose2D) -> HazardSet:
        """What the swept guard checks beside the scan's hazards: the remembered obstacle points and, while
        a frontal drop holds, the points of its edge line (body frame, m)."""
        edge = self.frontal_edge if self.frontal.active else None
        memory = self.obstacle_hazards(odometry_pose)
        return memory if edge is None else HazardSet.concat(memory, edge_hazards(edge, odometry_pose))


__all__ = ["Perception"]
