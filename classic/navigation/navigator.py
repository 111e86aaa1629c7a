"""NavPointToPoint (§C.4): drive through a list of points, each "reached" inside a circle of radius R.

Interpretation of the thesis, section by section:

* §C.4.1 (1): the route is a list of points; a point counts as reached as soon as the chair is inside
  the circle of radius ``R`` around it (§3.8: R = 1 m in test 3, 1.5 m in test 4).
* §C.4.2 (3) and Fig C.7, the shifted points A′: the plugin switched to the next point as soon as the
  chair touched the *near* side of a circle, so it never passed close to the centres and the odometry
  error piled up. The thesis' fix "adds a fixed value to each point of the list so that the robot
  reaches the second part of the circle": here each listed point A is moved **forward along the
  path** (by arc length, so a corner's A′ lies on the outgoing side) by ``shift_m``; the chair steers
  to A′ and A counts as reached when the chair enters the circle of radius R about A′. On a straight
  the switch then happens ``shift_m − R`` past A — with the default ``shift_m = R`` right abreast the
  centre A, i.e. on the boundary between the circle's first and second halves; ``R <= shift_m <= 2R``
  keeps the switch inside the far ("coloured") half. The last point is not shifted: it is the
  arrival point, reached within ``arrival_tol_m`` ("l'erreur du point d'arrivée", §C.4.1 (4)), not
  within R: the speed comes down to 0 on it. Passed off to the side by more than the tolerance, the
  chair turns in place to face it and drives straight at it again (``final_retries`` times, so it
  never orbits it), else it stops where it passed it.
  The thesis also asks to bring the points closer together (§C.4.2): the planner spaces them ≤ 2R.
* Pivot corners (project addition, not in the thesis): at a point where the path turns by
  ``pivot_turn_deg`` (45°) or more, A′ is never moved past the corner, the speed profile stops the
  chair on the corner point and it turns in place there until it faces the next A′. Cutting a 90°
  corner inside R = 1 m circles took the chair 0.53 m off the path (measured, perfect localisation):
  the whole margin of a 1.8 m sidewalk; pivoting keeps it within a few centimetres.
* §C.4.1 (2), §C.2.7, §B.3 ConstSpeedProfile: a constant cruise speed, slowed before sharp turns and
  to a stop at the final point (v ≤ sqrt(v_turn² + 2·b·d) for each point ahead, d its path distance
  less R for a sharp turn, so v ≤ v_turn inside the turn's circle until the chair leaves it),
  reduced with the heading error; linear and angular speeds pass through rate limiters bounding
  speed, acceleration and jerk (no sudden motion: user comfort).
* Steering: the thesis' plugin uses inverse kinematics with configurable "poles" (§C.4.1 (4)); this
  module uses a proportional heading law toward A′, ω = k·e (e = bearing to A′ − heading, rad),
  saturated at ``max_omega_rad_s`` — like pure pursuit with a look-ahead of 1 to 1 + spacing metres.
  On a straight with perfect localisation the targets are collinear with the chair, e → 0 and so
  does ω: no angular speed on straights (the thesis' complaint about its plugin in §3.8.3).
* §C.3: each joystick touch advances the list by 3 points (:meth:`NavPointToPoint.advance`); after a
  manual excursion :meth:`NavPointToPoint.rejoin` skips the points the chair overtook.

World frame: ENU metres (x east, y north), heading rad CCW from east; speeds m/s and rad/s.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError, WheelnavError
from classic.types import Command, Pose2D, wrap_angle

log = logging.getLogger(__name__)


class NavError(WheelnavError):
    """NavPointToPoint was given unusable input (no points, non-finite values, time going back)."""


@dataclass(frozen=True)
class NavConf:
    """NavPointToPoint settings (§C.4.1 (4): speeds, point radius, arrival error, steering gain)."""

    point_radius_m: float = 1.0
    """R: a point is reached inside this circle about its A′ (§3.8 test 3: 1 m; test 4: 1.5 m)."""
    shift_m: float = 1.0
    """A′ = A moved this far forward along the path (§C.4.2, Fig C.7); in [0, 2R]."""
    arrival_tol_m: float = 0.2
    """Arrival error allowed at the final point (§C.4.1 (4)): the chair stops once within it, or once it
    has passed the point (along its approach) within it sideways."""
    final_retries: int = 1
    """Passed the final point farther than ``arrival_tol_m`` (it lay off to the side): turn in place to
    face it and drive straight at it again, at most this many times; then stop where the chair is."""
    cruise_m_s: float = 0.8
    """Constant cruise speed (ConstSpeedProfile, §B.3)."""
    turn_speed_m_s: float = 0.4
    """Speed at a point where the path turns by ``sharp_turn_deg`` or more."""
    sharp_turn_deg: float = 30.0
    brake_m_s2: float = 0.25
    """Deceleration the speed profile plans with (below ``max_accel_m_s2``: room for the jerk limit)."""
    max_accel_m_s2: float = 0.4
    max_jerk_m_s3: float = 1.0
    max_omega_rad_s: float = 0.6
    max_alpha_rad_s2: float = 1.0
    """Angular acceleration limit."""
    max_yaw_jerk_rad_s3: float = 4.0
    heading_gain_1_s: float = 1.2
    """k of ω = k·e."""
    stop_heading_deg: float = 75.0
    """v falls linearly with |e| and is 0 beyond this heading error (the chair turns in place)."""
    final_steer_m: float = 0.5
    """Closer than this to the final point, hold the last segment's heading instead of aiming."""
    pivot_turn_deg: float = 45.0
    """Points where the path turns by this or more are pivots: no A′ lies past them (the chair is not
    steered across the corner), the speed profile stops the chair on the corner point and it turns in
    place there. A sidewalk's 90° corner cut inside R = 1 m circles takes the chair 0.5 m off the path,
    the whole margin of a 1.8 m sidewalk (0.55 m from its centreline to the chair's side reaching the
    edge); pivoting keeps it within 0.2 m. 180 disables pivots."""
    pivot_radius_m: float = 0.2
    """A pivot point is reached within this distance of it (or once the chair has drawn level with it)."""
    pivot_heading_deg: float = 10.0
    """After a pivot point the chair turns in place until its heading error is below this."""
    stop_speed_m_s: float = 0.02
    """Below this commanded speed the chair counts as stopped (for :attr:`NavPointToPoint.done`)."""
    advance_points: int = 3
    """Points skipped per joystick touch (§C.3)."""
    rejoin_window_m: float = 30.0
    """:meth:`NavPointToPoint.rejoin` looks for the chair on the path this far ahead of the target."""
    nominal_dt_s: float = 0.1
    """Period assumed for the first step only (the 10 Hz Acropolis clock, §B.3)."""

    def __post_init__(self) -> None:
        positive = (
            "point_radius_m",
            "arrival_tol_m",
            "cruise_m_s",
            "turn_speed_m_s",
            "brake_m_s2",
            "max_accel_m_s2",
            "max_jerk_m_s3",
            "max_omega_rad_s",
            "max_alpha_rad_s2",
            "max_yaw_jerk_rad_s3",
            "heading_gain_1_s",
            "stop_heading_deg",
            "stop_speed_m_s",
            "rejoin_window_m",
            "nominal_dt_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"NavConf.{name} must be a positive number, got {value!r}")
        if not 0.0 <= self.shift_m <= 2.0 * self.point_radius_m:
            raise ConfigError(f"NavConf.shift_m must be in [0, 2·point_radius_m], got {self.shift_m}")
        if self.turn_speed_m_s > self.cruise_m_s:
            raise ConfigError("NavConf.turn_speed_m_s must not exceed cruise_m_s")
        if not 0.0 < self.pivot_turn_deg <= 180.0 or not 0.0 < self.pivot_heading_deg < self.stop_heading_deg:
            raise ConfigError("NavConf.pivot_turn_deg must be in (0, 180], pivot_heading_deg in (0, stop_heading_deg)")
        if not self.pivot_radius_m > 0.0:
            raise ConfigError(f"NavConf.pivot_radius_m must be > 0, got {self.pivot_radius_m}")
        if not self.final_steer_m >= 0.0 or not 0.0 < self.sharp_turn_deg < 180.0:
            raise ConfigError("NavConf.final_steer_m must be >= 0 and sharp_turn_deg in (0, 180)")
        if self.advance_points < 0:
            raise ConfigError(f"NavConf.advance_points must be >= 0, got {self.advance_points}")
        if self.final_retries < 0:
            raise ConfigError(f"NavConf.final_retries must be >= 0, got {self.final_retries}")


class JerkLimiter:
    """A scalar that follows a target with bounded value, rate (1st difference) and jerk (2nd).

    Discrete in the emitted samples: with ``rate_k = (x_k − x_{k−1})/dt``, every step keeps
    ``|x| <= max_value``, ``|rate| <= max_rate`` and
    ``|rate_k − rate_{k−1}| <= max_jerk·dt``. The rate is chosen so the value can still come to rest
    exactly on the target by lowering the rate one jerk step at a time (no overshoot for a fixed
    target), and the last small step snaps onto the target (no limit cycle: no chatter around 0).
    """

    def __init__(self, max_value: float, max_rate: float, max_jerk: float, value: float = 0.0):
        self.max_value, self.max_rate, self.max_jerk = float(max_value), float(max_rate), float(max_jerk)
        self.value, self.rate = float(value), 0.0

    def reset(self, value: float = 0.0) -> None:
        self.value, self.rate = float(value), 0.0

    def _brake_rate(self, distance: float, step_j: float, dt_s: float) -> float:
        """Largest rate (>= 0) from which lowering it by ``step_j`` a step stops within ``distance``."""
        if distance <= 0.0:
            return 0.0
        n = math.floor(0.5 * (math.sqrt(1.0 + 8.0 * distance / (step_j * dt_s)) - 1.0))
        return n * step_j

    def step(self, target: float, dt_s: float) -> float:
        step_j = self.max_jerk * dt_s  # the largest change of rate in one step
        target = min(max(target, -self.max_value), self.max_value)
        delta = target - self.value
        snap = delta / dt_s
        if abs(snap) <= step_j and abs(snap - self.rate) <= step_j:
            self.value, self.rate = float(target), snap
            return self.value
        wanted = math.copysign(min(self.max_rate, self._brake_rate(abs(delta), step_j, dt_s)), delta)
        up = min(self.max_rate, self._brake_rate(self.max_value - self.value, step_j, dt_s))
        down = min(self.max_rate, self._brake_rate(self.value + self.max_value, step_j, dt_s))
        lo, hi = max(self.rate - step_j, -down), min(self.rate + step_j, up)
        if lo > hi:  # only after an outside change of the bounds: keep the jerk limit
            lo, hi = self.rate - step_j, self.rate + step_j
        self.rate = min(max(wanted, lo), hi)
        self.value += self.rate * dt_s
        return self.value


def path_arclength(points_xy: np.ndarray) -> np.ndarray:
    """Cumulative arc length (m) at each point of a polyline (N, 2)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points_xy, axis=0).T))])


def point_at(points_xy: np.ndarray, s_cum: np.ndarray, s_m: float) -> np.ndarray:
    """The point at arc length ``s_m`` along the polyline (clamped to its ends)."""
    s = min(max(s_m, 0.0), float(s_cum[-1]))
    i = min(int(np.searchsorted(s_cum, s, side="right")) - 1, len(points_xy) - 2)
    seg = s_cum[i + 1] - s_cum[i]
    f = 0.0 if seg <= 0.0 else (s - s_cum[i]) / seg
    return points_xy[i] + f * (points_xy[i + 1] - points_xy[i])


def shifted_points(points_xy: np.ndarray, shift_m: float, pivots: np.ndarray | None = None) -> np.ndarray:
    """A′ of every point (§C.4.2, Fig C.7): moved ``shift_m`` forward along the path; the last kept.

    ``pivots`` (bool per point): no A′ is moved past a pivot point (a pivot's A′ is the point itself).
    """
    s_cum = path_arclength(points_xy)
    limit = np.full(len(s_cum), s_cum[-1])
    if pivots is not None:
        nxt = s_cum[-1]
        for i in range(len(s_cum) - 1, -1, -1):  # arc length of the next pivot at or after each point
            if pivots[i]:
                nxt = s_cum[i]
            limit[i] = nxt
    ends = np.minimum(s_cum[:-1] + shift_m, limit[:-1])
    out = np.array([point_at(points_xy, s_cum, s) for s in ends] + [points_xy[-1]])
    return out.reshape(-1, 2)


def turn_angles_rad(points_xy: np.ndarray) -> np.ndarray:
    """|heading change| (rad) at each point; 0 at both ends."""
    d = np.diff(points_xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    turns = np.abs(np.angle(np.exp(1j * np.diff(h))))
    return np.concatenate([[0.0], turns, [0.0]])


class NavPointToPoint:
    """The NavPointToPoint plugin (§C.4): ``set_points`` then one :meth:`step` per control tick."""

    def __init__(self, conf: NavConf | None = None):
        self.conf = conf or NavConf()
        c = self.conf
        self._v = JerkLimiter(c.cruise_m_s, c.max_accel_m_s2, c.max_jerk_m_s3)
        self._w = JerkLimiter(c.max_omega_rad_s, c.max_alpha_rad_s2, c.max_yaw_jerk_rad_s3)
        self._points = np.zeros((0, 2))
        self._targets = np.zeros((0, 2))
        self._s = np.zeros(0)
        self._v_allow = np.zeros(0)
        self._slow_radius = np.zeros(0)
        self._index = 0
        self._done = False
        self._arrived = False
        self._final_dir: np.ndarray | None = None
        self._final_tries = 0
        self._last_t: float | None = None

    # ------------------------------------------------------------------ the list of points
    def set_points(self, points_xy, start_index: int = 0, reset_speeds: bool = False) -> None:
        """Load a new list (M, 2) of ENU points (m); navigation resumes at ``start_index``.

        Consecutive duplicates are dropped. The commanded speeds are kept (a new list while moving
        must not jerk the chair) unless ``reset_speeds``.
        """
        pts = np.asarray(points_xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 1 or not np.all(np.isfinite(pts)):
            raise NavError(f"points must be a finite (M>=1, 2) array, got shape {pts.shape}")
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        if not keep.all():
            start_index = int(np.count_nonzero(keep[: start_index + 1])) - 1 if start_index > 0 else 0
        pts = pts[keep]
        if len(pts) == 1:
            pts = np.vstack([pts, pts])  # one point: a zero-length final segment, handled as arrival
        if not 0 <= start_index < len(pts):
            raise NavError(f"start_index {start_index} outside the list of {len(pts)} points")
        self._points = pts
        self._s = path_arclength(pts)
        c = self.conf
        turns = turn_angles_rad(pts)
        self._pivot = turns >= math.radians(c.pivot_turn_deg) - 1e-9
        self._pivot[[0, -1]] = False
        self._targets = shifted_points(pts, c.shift_m, self._pivot)
        sharp = turns >= math.radians(c.sharp_turn_deg)
        self._v_allow = np.where(sharp, c.turn_speed_m_s, c.cruise_m_s)
        self._v_allow[-1] = 0.0
        self._slow_radius = np.where(sharp, c.point_radius_m, 0.0)
        self._slow_radius[-1] = 0.0
        self._index = int(start_index)
        self._done = False
        self._pivoting = False
        self._arrived = False
        self._final_dir, self._final_tries = None, 0
        if reset_speeds:
            self._v.reset()
            self._w.reset()

    @property
    def points(self) -> np.ndarray:
        """The listed points (M, 2), ENU m."""
        return self._points

    @property
    def targets(self) -> np.ndarray:
        """The shifted points A′ the chair steers to (M, 2), ENU m."""
        return self._targets

    @property
    def current_index(self) -> int:
        return self._index

    @property
    def target_xy(self) -> np.ndarray:
        """A′ of the current point."""
        return self._targets[self._index]

    @property
    def remaining_points(self) -> np.ndarray:
        """The points not yet reached, current one first (K, 2)."""
        return self._points[self._index :]

    @property
    def done(self) -> bool:
        """True once the chair has stopped at the final point."""
        return self._done

    @property
    def last_index(self) -> int:
        return len(self._points) - 1

    def advance(self, n: int | None = None) -> int:
        """Skip ``n`` points (default ``advance_points`` = 3, one joystick touch, §C.3); new index."""
        n = self.conf.advance_points if n is None else int(n)
        if n < 0:
            raise NavError(f"advance needs n >= 0, got {n}")
        self._index = min(self._index + n, self.last_index)
        return self._index

    def take_corner(self, pose: Pose2D) -> bool:
        """The chair is held short of the current pivot point (a drop ahead, e.g. the street beyond an
        outer corner seen by the laser while the localisation lags): if it is within R of that point,
        count the point as reached and turn there. True if it did."""
        k, p = self._index, _pose_xy(pose)
        gap = float(np.hypot(*(self._points[k] - p)))
        if k < self.last_index and self._pivot[k] and gap <= self.conf.point_radius_m:
            log.info("pivot point %d taken %.2f m short of it", k, gap)
            self._index += 1
            self._pivoting = True
            return True
        return False

    def rejoin(self, pose: Pose2D, travelled_m: float | None = None) -> int:
        """After a manual excursion, rejoin at the nearest point AHEAD of the chair (§C.3); new index.

        The distance travelled along the route is measured by projecting the chair's position onto
        the point polyline, searching the segment before the current point and those up to a window
        beyond it: ``travelled_m`` + R when the caller gives the distance the odometry measured during
        the manual mode (the chair cannot be further along the route than that), else
        ``rejoin_window_m`` (a window, so a closed loop's far side never matches). The
        points whose arc length is at or behind that projection were overtaken during the manual
        mode and are skipped; the first point strictly ahead becomes the current one. The list is
        never moved back before the current point.
        """
        p = _pose_xy(pose)
        pts, s = self._points, self._s
        first = max(self._index - 1, 0)
        if travelled_m is None:
            window = self.conf.rejoin_window_m
        elif math.isfinite(travelled_m) and travelled_m >= 0.0:
            window = travelled_m + self.conf.point_radius_m
        else:
            raise NavError(f"rejoin: travelled_m must be a finite distance >= 0, got {travelled_m!r}")
        s_max = s[self._index] + window
        last_seg = min(int(np.searchsorted(s, s_max, side="right")), len(pts) - 1)
        a, b = pts[first:last_seg], pts[first + 1 : last_seg + 1]
        if len(a) == 0:
            return self._index
        d = b - a
        l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
        f = np.clip(np.einsum("ij,ij->i", p - a, d) / l2, 0.0, 1.0)
        dist = np.hypot(*(a + f[:, None] * d - p).T)
        j = int(np.argmin(dist))
        s_proj = s[first + j] + f[j] * math.sqrt(l2[j])
        ahead = np.nonzero(s[self._index :] > s_proj + 1e-9)[0]
        new = self._index + int(ahead[0]) if len(ahead) else self.last_index
        log.debug("rejoin: projection at s=%.2f m, index %d -> %d", s_proj, self._index, new)
        self._index = new
        self._done = False
        return new

    # ------------------------------------------------------------------ control
    def step(self, pose: Pose2D, t_s: float) -> Command:
        """One control tick: the pose estimate (ENU m, rad) at time ``t_s`` (s) -> Command "navigator"."""
        if len(self._points) == 0:
            raise NavError("step() before set_points()")
        p = _pose_xy(pose)
        if not math.isfinite(pose.theta_rad) or not math.isfinite(t_s):
            raise NavError("step: pose heading and time must be finite")
        if self._last_t is None:
            dt = self.conf.nominal_dt_s
        else:
            dt = t_s - self._last_t
            if dt < 0.0:
                raise NavError(f"step: time went back from {self._last_t} s to {t_s} s")
            if dt == 0.0:
                return Command(self._v.value, self._w.value, "navigator")
        self._last_t = t_s
        v_ref, w_ref = self._references(p, pose.theta_rad)
        v = self._v.step(v_ref, dt)
        w = self._w.step(w_ref, dt)
        last = self._index == self.last_index
        if last and not self._done and self._arrived and v <= self.conf.stop_speed_m_s:
            self._done = True
            err = float(np.hypot(*(p - self._points[-1])))
            if err > self.conf.arrival_tol_m:
                log.warning(
                    "navigator stopped %.2f m from the final point (tolerance %.2f m)", err, self.conf.arrival_tol_m
                )
        return Command(v, w, "navigator")

    def _references(self, p: np.ndarray, theta: float) -> tuple[float, float]:
        """Advance past reached points, then the wanted (v, ω) before the rate limits."""
        c = self.conf
        while self._index < self.last_index and self._reached(p, self._index):
            if self._pivot[self._index]:
                self._pivoting = True
            self._index += 1
        if self._done:
            return 0.0, 0.0
        k = self._index
        final = self._points[-1]
        seg = self._points[-1] - self._points[-2]
        seg_len = float(np.hypot(*seg))
        u_last = seg / seg_len if seg_len > 0 else np.array([math.cos(theta), math.sin(theta)])
        self._arrived = False
        if k == self.last_index:
            if self._final_dir is not None:
                u_last = self._final_dir  # re-approaching a final point passed off to the side
            to_final = final - p
            along = float(to_final @ u_last)  # signed distance still to go along the approach
            dist_final = float(np.hypot(*to_final))
            if dist_final <= c.arrival_tol_m * 0.25:
                self._arrived = True
                return 0.0, 0.0
            if along <= 0.0:  # the point is passed (abeam or behind)
                if dist_final <= c.arrival_tol_m or self._final_tries >= c.final_retries:
                    self._arrived = True
                    return 0.0, 0.0
                self._final_tries += 1  # off to the side: turn to face it, then straight at it
                self._final_dir = u_last = to_final / dist_final
                self._pivoting = True
                along = dist_final
                log.info("final point passed %.2f m off: re-approach %d", dist_final, self._final_tries)
        # speed profile: v <= sqrt(v_allow_j² + 2 b d_j) over the points ahead (d_j: path distance)
        d_cur = float(np.hypot(*(self._points[k] - p)))
        if k == self.last_index:
            d_cur = max(along, 0.0)
        d_path = d_cur + (self._s[k:] - self._s[k])
        d_j = np.maximum(d_path - self._slow_radius[k:], 0.0)  # a sharp turn is taken slowly in its circle
        v_prof = float(np.min(np.sqrt(self._v_allow[k:] ** 2 + 2.0 * c.brake_m_s2 * d_j)))
        pivots = self._pivot[k:]
        if pivots.any():  # ... and a pivot corner is stopped on
            v_prof = min(v_prof, float(np.sqrt(2.0 * c.brake_m_s2 * d_path[pivots].min())))
        if k > 0 and np.hypot(*(self._points[k - 1] - p)) <= c.point_radius_m:
            v_prof = min(v_prof, float(self._v_allow[k - 1]))  # still inside a sharp turn's circle
        target = self._targets[k]
        to_target = target - p
        if k == self.last_index and float(np.hypot(*to_target)) <= c.final_steer_m:
            err = wrap_angle(math.atan2(u_last[1], u_last[0]) - theta)
        else:
            err = wrap_angle(math.atan2(to_target[1], to_target[0]) - theta)
        w_ref = float(np.clip(c.heading_gain_1_s * err, -c.max_omega_rad_s, c.max_omega_rad_s))
        if self._pivoting:  # past a pivot corner: turn in place until facing the next target
            if abs(err) > math.radians(c.pivot_heading_deg):
                return 0.0, w_ref
            self._pivoting = False
        v_head = c.cruise_m_s * max(0.0, 1.0 - abs(err) / math.radians(c.stop_heading_deg))
        return min(c.cruise_m_s, v_prof, v_head), w_ref

    def _reached(self, p: np.ndarray, i: int) -> bool:
        """Point i is reached: inside R of its A′; a pivot point within ``pivot_radius_m`` of it or level
        with it (the chair's projection on the incoming segment at or past the point)."""
        if not self._pivot[i]:
            return bool(np.hypot(*(p - self._targets[i])) <= self.conf.point_radius_m)
        d = self._points[i] - p
        if np.hypot(*d) <= self.conf.pivot_radius_m:
            return True
        seg = self._points[i] - self._points[i - 1]
        return bool(np.hypot(*d) <= self.conf.point_radius_m and float(d @ seg) <= 0.0)


def _pose_xy(pose: Pose2D) -> np.ndarray:
    p = np.array([pose.x_m, pose.y_m], dtype=float)
    if not np.all(np.isfinite(p)):
        raise NavError(f"pose must be finite, got {pose}")
    return p
