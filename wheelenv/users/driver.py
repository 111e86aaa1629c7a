"""The simulated user's local driving: around what they have noticed, slower near it, stop and give up.

:class:`LocalDriver` sits on top of the route intent (:mod:`wheelenv.users.intent`). It works in the
frame of the user's path (arc length s, lateral d + left) with the hazards of a
:class:`~wheelenv.users.perception.SeenWorld` the user has *noticed* (never the controller's state):

- the nearest noticed hazard ahead and those starting within ``group_m`` after it form the obstacle;
  the driver picks the free lateral offset closest to where the chair is, keeping ``clearance_m``
  between the chair's side and each hazard and ``edge_margin_m`` from a drop edge or wall, squeezing
  down to ``min_clearance_m`` when the wide berth does not fit, and pursues the path shifted by it from
  ``shift_ahead_m`` before the hazard until the chair has passed it;
- it slows within ``slow_within_m`` of a hazard and in narrow places;
- when no offset fits (the way is closed as far as they can see: a hole or bins across the sidewalk)
  it stops ``stop_gap_m`` before it (the drive axle; the footrest is ahead of it), waits ``wait_s``,
  backs off ``backoff_m`` and tries again from the other side; after ``attempts`` tries it gives up:
  :attr:`blocked` (the stick released, the episode ends ``blocked``);
- when the chair makes no headway for ``stuck_s`` although they push (wedged, or held), it also waits,
  backs off and tries the other side, but does not give up for that;
- backing off stops short of a hazard they have noticed behind the chair, and of a drop edge or wall
  behind it; a turn on the spot goes the way that does not swing the chair into a noticed hazard, and
  the other way round when it is held (:meth:`LocalDriver.turn_on_spot`).

Without a noticed hazard ahead it passes the route intent through unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Point
from shapely.ops import nearest_points

from classic.types import Pose2D, wrap_angle
from wheelenv.users.intent import IntentConf, Polyline, lookahead_m, pursue_point
from wheelenv.users.perception import SeenWorld


@dataclass(frozen=True)
class DriverConf:
    """A competent local driver (SI units)."""

    clearance_m: float = 0.3
    """Gap kept between the chair's side and a hazard when there is room."""
    min_clearance_m: float = 0.1
    """The least gap accepted when squeezing through."""
    edge_margin_m: float = 0.1
    """Gap kept between the chair's side and a drop edge or wall while avoiding."""
    chair_half_width_m: float = 0.36
    horizon_m: float = 6.0
    """Noticed hazards farther ahead than this do not yet shape the path."""
    shift_ahead_m: float = 2.5
    """The lateral shift begins when the pursuit target comes this close to the hazard."""
    rear_m: float = 0.6
    """A hazard is passed when it is this far behind the drive axle (the chair's rear)."""
    front_m: float = 0.9
    """The chair's front (footrest) ahead of the drive axle."""
    min_lookahead_m: float = 0.8
    """Swerving round a hazard, the pursuit lookahead shrinks so that the offset is reached before the
    front reaches the hazard, down to this."""
    swerve_m: float = 0.2
    """A lateral shift larger than this still to make is a swerve, driven at ``slow_factor``."""
    group_m: float = 3.0
    """Hazards starting within this distance after the nearest one ends are passed at one offset (the
    generator's passage window, ``wheelenv.world.passage``)."""
    slow_within_m: float = 2.0
    slow_factor: float = 0.5
    """Speed fraction of the cruise at a hazard, and through a squeeze or a narrow gap."""
    narrow_play_m: float = 0.3
    """A free gap with less lateral play than this is narrow."""
    behind_m: float = 0.3
    """Backing off stops this far short of a noticed hazard behind the chair's rear (``rear_m``)."""
    stop_gap_m: float = 1.2
    wait_s: float = 2.0
    backoff_m: float = 1.0
    backoff_m_s: float = 0.3
    attempts: int = 2
    stuck_s: float = 8.0
    spin_progress_rad: float = 0.3
    """A turn on the spot that gains less than this in ``stuck_s`` is held: they try the other way."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_clearance_m <= self.clearance_m:
            raise ValueError("DriverConf needs 0 <= min_clearance_m <= clearance_m")
        for name in ("chair_half_width_m", "horizon_m", "slow_within_m", "stop_gap_m", "backoff_m", "backoff_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"DriverConf.{name} must be > 0")
        if not 0.0 < self.slow_factor <= 1.0 or self.attempts < 1 or self.wait_s < 0.0 or self.stuck_s <= 0.0:
            raise ValueError("DriverConf: slow_factor in (0, 1], attempts >= 1, wait_s >= 0, stuck_s > 0")


def free_intervals(lo: float, hi: float, blocked: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The parts of [lo, hi] outside every ``blocked`` interval (sorted)."""
    out, cur = [], lo
    for a, b in sorted(blocked):
        if a > cur:
            out.append((cur, min(a, hi)))
        cur = max(cur, b)
        if cur >= hi:
            break
    if cur < hi:
        out.append((cur, hi))
    return [(a, b) for a, b in out if b >= a]


def nearest_in(intervals: list[tuple[float, float]], d: float) -> tuple[float, float]:
    """(the point of ``intervals`` nearest ``d``, the width of its interval)."""
    best = min(intervals, key=lambda ab: abs(min(max(d, ab[0]), ab[1]) - d))
    return min(max(d, best[0]), best[1]), best[1] - best[0]


class LocalDriver:
    """Turns the route intent into a person's driving among noticed hazards (module docstring)."""

    def __init__(self, conf: DriverConf, intent: IntentConf, clearance_bias_m: float = 0.0):
        self.conf = conf
        self.intent_conf = intent
        self.clearance_m = max(conf.clearance_m + clearance_bias_m, 0.0)
        self.min_clearance_m = max(conf.min_clearance_m + clearance_bias_m, 0.0)
        """The clearances actually kept (a misjudging user's are biased low)."""

    def relocate(self) -> None:
        """The chair is somewhere else on the path (carried): find the station afresh on the next tick."""
        self._s = None

    def reset(self, path: Polyline, world: SeenWorld, edge_missed: tuple[bool, bool], t_s: float) -> None:
        self.path, self.world = path, world
        c, e = self.conf, world.edges
        reach = c.chair_half_width_m + c.edge_margin_m
        self.corridor = (
            e.right_m + (-0.3 if edge_missed[0] else reach),
            e.left_m - (-0.3 if edge_missed[1] else reach),
        )
        self._edge_missed = edge_missed
        self.state = "drive"
        self.side = 0.0
        """+1 / -1: the side (left / right) of the next attempt; 0: the nearer free offset."""
        self.attempt = 0
        self.blocked = False
        self._since = t_s
        self._mark = (t_s, None)  # (time, s) of the last headway check
        self._s = None
        self._d = 0.0
        self.avoiding = False
        self._spin = 0.0
        """+1 / -1: the way round a held turn on the spot is tried instead; 0: the intent's."""
        self._spin_mark: tuple[float, float] | None = None

    # -- path frame -------------------------------------------------------------------------------
    def _station(self, x: float, y: float) -> tuple[float, float]:
        """(s, signed d + left) of the chair on the path, near the last one."""
        s, d = self._path_frame(x, y, None if self._s is None else (self._s - 1.0, self._s + 3.0))
        self._s = s
        return s, d

    def _path_frame(self, x: float, y: float, window: tuple[float, float] | None = None) -> tuple[float, float]:
        """(s, signed d + left) of a point on the path (within the arc-length ``window`` if given)."""
        p = self.path
        s, dist = p.project((x, y)) if window is None else p.project((x, y), *window)
        k = min(int(np.searchsorted(p.cum, s, side="right")) - 1, len(p.seg) - 1)
        (ax, ay), (dx, dy) = p.pts[k], p.seg[k]
        return s, dist if dx * (y - ay) - dy * (x - ax) >= 0.0 else -dist

    def _offset_point(self, s: float, d: float) -> tuple[float, float]:
        p = self.path
        x, y = p.point_xy(s)
        k = min(int(np.searchsorted(p.cum, min(max(s, 0.0), p.length), side="right")) - 1, len(p.seg) - 1)
        nx, ny = -p.seg[k, 1] / p.seg_len[k], p.seg[k, 0] / p.seg_len[k]
        return x + nx * d, y + ny * d

    # -- the decision ------------------------------------------------------------------------------
    def _plan(self, s: float, d: float, direction: float, noticed: np.ndarray):
        """(distance to the obstacle ahead, its far end's distance, lateral target, play, squeezed) or
        None without one; lateral target None when the way is closed."""
        w, c = self.world, self.conf
        ahead_lo = np.where(direction > 0, w.s_lo - s, s - w.s_hi)
        ahead_hi = np.where(direction > 0, w.s_hi - s, s - w.s_lo)
        cand = noticed & (ahead_hi > -c.rear_m) & (ahead_lo < c.horizon_m)
        if not cand.any():
            return None
        idx = np.flatnonzero(cand)
        near = float(ahead_lo[idx].min())
        first_end = float(ahead_hi[idx][np.argmin(ahead_lo[idx])])
        group = idx[ahead_lo[idx] <= first_end + c.group_m]  # passed at one offset: no chicanes
        far = float(ahead_hi[group].max())
        lo, hi = self.corridor
        pref = d if self.side == 0.0 else self.side * math.inf
        for clearance, squeezed in ((self.clearance_m, False), (self.min_clearance_m, True)):
            reach = c.chair_half_width_m + clearance
            spans = [(float(w.d_lo[i]) - reach, float(w.d_hi[i]) + reach) for i in group]
            free = free_intervals(lo, hi, spans) if lo <= hi else []
            if free:
                target, play = nearest_in(free, pref)
                return near, far, target, play, squeezed
        return near, far, None, 0.0, True

    def turn_on_spot(self, t_s: float, pose: Pose2D, v: float, omega: float, noticed: np.ndarray) -> float:
        """ω rad/s of a command (v, ω). A turn on the spot goes the way that sweeps clear of the noticed
        hazards (the other way when only that one is clear); when the chair does not turn for ``stuck_s``
        although they push (held), they try the other way round, until the turn on the spot ends."""
        if not (abs(v) < 0.05 and omega != 0.0):
            self._spin, self._spin_mark = 0.0, None
            return omega
        if self._spin:
            omega = math.copysign(omega, self._spin)
        if self._sweeps_into(pose, omega, noticed) and not self._sweeps_into(pose, -omega, noticed):
            omega = -omega
        t0, th0 = self._spin_mark or (t_s, pose.theta_rad)
        if abs(wrap_angle(pose.theta_rad - th0)) >= self.conf.spin_progress_rad:
            t0, th0 = t_s, pose.theta_rad
        elif t_s - t0 >= self.conf.stuck_s:  # held: the other way round
            self._spin = -math.copysign(1.0, omega)
            t0, th0 = t_s, pose.theta_rad
        self._spin_mark = (t0, th0)
        return omega

    def _sweeps_into(self, pose: Pose2D, omega: float, noticed: np.ndarray) -> bool:
        """Would a half turn on the spot toward ``omega``'s side hit a noticed hazard? The front corners
        sweep the turning side and ahead at their radius, the rear corners all round at theirs."""
        c, w = self.conf, self.world
        r_front = math.hypot(c.front_m, c.chair_half_width_m)
        r_rear = math.hypot(c.rear_m, c.chair_half_width_m)
        side = math.copysign(1.0, omega)
        axle = Point(pose.x_m, pose.y_m)
        near = noticed & (np.hypot(w.xy[:, 0] - pose.x_m, w.xy[:, 1] - pose.y_m) < r_front + w.radius)
        for i in np.flatnonzero(near):
            hit, _ = nearest_points(w.polygons[i], axle)  # the footprint's point nearest the axle
            left = -(hit.x - pose.x_m) * math.sin(pose.theta_rad) + (hit.y - pose.y_m) * math.cos(pose.theta_rad)
            dist = w.polygons[i].distance(axle)
            if dist < r_rear or (dist < r_front and side * left > -c.chair_half_width_m):
                return True
        return False

    def drive(self, t_s: float, pose: Pose2D, speed_m_s: float, want: tuple[float, float], direction: float, noticed):
        """(v m/s, ω rad/s): the route intent ``want`` adjusted for the noticed hazards."""
        c, ic = self.conf, self.intent_conf
        s, d = self._station(pose.x_m, pose.y_m)
        self.avoiding = False
        if self.blocked:
            return 0.0, 0.0
        if self.state == "wait":
            if t_s - self._since >= c.wait_s:
                self.state, self._since, self._back_from = "back", t_s, s
            return 0.0, 0.0
        if self.state == "back":
            done = abs(s - self._back_from) >= c.backoff_m or t_s - self._since >= 2.0 * c.backoff_m / c.backoff_m_s
            if done or self._behind(s, d, direction, noticed) or self._edge_behind(pose):
                self.state, self._mark = "drive", (t_s, s)
            else:
                return -c.backoff_m_s, 0.0
        self._d = d
        plan = self._plan(s, d, direction, noticed)
        if plan is None:
            self.side = 0.0  # nothing ahead: the next obstacle is passed on its nearer side
            self._headway(t_s, s, want[0])
            return want
        near, _far, target, play, squeezed = plan
        if target is None:  # closed as far as they can see: stop before it, then wait / back off / give up
            self.avoiding = True
            if near <= c.stop_gap_m:
                self._retry(t_s, d, give_up=True)
                return 0.0, 0.0
            v_cap = min(ic.cruise_m_s, 0.8 * (near - c.stop_gap_m) + 0.1)
            return min(want[0], v_cap), want[1]
        look = lookahead_m(ic, speed_m_s)
        if look + c.shift_ahead_m < near:  # not yet: the route as intended
            self._headway(t_s, s, want[0])
            return want
        self.avoiding = True
        v_cap = ic.cruise_m_s * max(c.slow_factor, min(1.0, max(near, 0.0) / c.slow_within_m))
        if squeezed or play < c.narrow_play_m or abs(target - d) > c.swerve_m:
            v_cap = min(v_cap, c.slow_factor * ic.cruise_m_s)
        look = max(c.min_lookahead_m, min(look, near - c.front_m))  # reach the offset before the front does
        v, omega = pursue_point(ic, pose, self._offset_point(s + direction * look, target), v_cap)
        if want[0] <= 0.0:  # the route intent says stop (arrived, turning on the spot): keep that speed
            v = min(v, max(want[0], 0.0))
        self._headway(t_s, s, v)
        return v, omega

    def _behind(self, s: float, d: float, direction: float, noticed: np.ndarray) -> bool:
        """A noticed hazard right behind the chair (within ``rear_m`` + ``behind_m`` of the axle, across its
        width): backing off stops there (people remember the bench they have just passed)."""
        w, c = self.world, self.conf
        back = np.where(direction > 0, s - w.s_hi, w.s_lo - s)  # axle to the hazard's near end, behind
        reach = c.chair_half_width_m + self.min_clearance_m
        across = (w.d_lo - reach < d) & (d < w.d_hi + reach)
        return bool(np.any(noticed & across & (back > -c.rear_m) & (back < c.rear_m + c.behind_m)))

    def _edge_behind(self, pose: Pose2D) -> bool:
        """The point ``rear_m`` + ``behind_m`` behind the axle, along the chair's heading, is past a drop
        edge or wall they know of: backing off stops (a chair turned across the sidewalk backs toward
        the far curb)."""
        c, e = self.conf, self.world.edges
        back = c.rear_m + c.behind_m
        x, y = pose.x_m - back * math.cos(pose.theta_rad), pose.y_m - back * math.sin(pose.theta_rad)
        _, d = self._path_frame(x, y)
        right = e.right_kind != "flush" and not self._edge_missed[0] and d < e.right_m
        left = e.left_kind != "flush" and not self._edge_missed[1] and d > e.left_m
        return right or left

    def _headway(self, t_s: float, s: float, v_wanted: float) -> None:
        """Watch for no progress while pushing: then wait, back off and try the other side."""
        t0, s0 = self._mark
        if v_wanted < 0.2 or s0 is None:
            self._mark = (t_s, s)
            return
        if abs(s - s0) >= 0.3:
            self._mark = (t_s, s)
        elif t_s - t0 >= self.conf.stuck_s:
            self._retry(t_s, self._d, give_up=False)

    def _retry(self, t_s: float, d: float, give_up: bool) -> None:
        if give_up:
            self.attempt += 1
            if self.attempt > self.conf.attempts:
                self.blocked = True
                return
        self.side = -1.0 if d > 0.0 else 1.0  # the other side from where the chair is
        self.state, self._since = "wait", t_s
        self._mark = (t_s, None)
