"""Kidnapping detection (§3.7.2): the chair was carried somewhere else (a bus, a lift, a helper).

The wheels saw nothing, so the odometry still believes the old pose, and the GPS disagrees with it:
every fix lands far outside the χ² gate. A GPS error step (multipath, a satellite change: the receiver
model's jumps of 3-12 m lasting 2-30 s) looks the same for a while, so the watch asks for what only a
transport gives: the displacement *persists while the odometry says the chair does not move*.

1. *Suspected*: every fix for ``after_s`` seconds (at least ``min_fixes`` of them) was at least ``jump_m``
   metres from the estimate (bias-corrected). Such far fixes are held back from the localizer while the
   streak lasts (its own recovery, after ``LocalizerConf.recover_after_s`` of rejections, would re-take the
   bias and absorb the transport); a nearer fix ends the streak. :attr:`KidnapWatch.lost` is True: the
   controller stops the chair (its position is in doubt either way).
2. *Confirmed*: from the chair at rest (the odometry still for ``still_s``), while the odometry measures no
   more than ``confirm_travel_m`` of travel, the fixes stay ``jump_m`` or more away, consistently (their
   distances within ``consistent_m`` of each other: one place, not a wandering error), for ``confirm_s``
   seconds. A fix back within ``jump_m`` first ends the suspicion (a
   GPS error step that ended: the chair drives on, nothing restarted; :attr:`KidnapWatch.false_alarms`).
   Confirmed, the watch asks for the restart: the position from the median of the confirmation's fixes
   (:attr:`KidnapWatch.confirmation`; the localizer's ``restart_from_gps``: all were taken at rest in one
   place, so a GPS error step over less than half of the window does not move it, where the latest fix
   alone carried the step's metres into the restart), the heading from the route's bearing there
   (σ ``restart_sigma_theta_rad``), the navigator rejoining the route at the nearest point ahead.

A GPS error step that outlasts the suspicion and the confirmation (``after_s + confirm_s`` plus the time
to stop) is still taken for a transport; the restart then puts the chair where the GPS says, and the
step's end, another displacement, is caught the same way.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from classic.errors import ConfigError
from classic.types import Odometry

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KidnapWatchConf:
    """When persistent GPS rejections mean the chair was carried off (SI units)."""

    enabled: bool = True
    jump_m: float = 5.0
    """A rejected fix counts only this far (m) or further from the estimate (bias-corrected)."""
    after_s: float = 2.0
    """Rejections in a row for this long (s) mean the chair was moved: stop."""
    min_fixes: int = 2
    """... and at least this many rejected fixes."""
    still_s: float = 1.0
    """The restart waits until the odometry has measured no motion for this long (s)."""
    confirm_s: float = 30.0
    """With the chair at rest, the fixes must stay far, consistently, this long (s) before the restart:
    longer than a receiver's error step lasts (multipath, a satellite change, §2.11; the simulated GPS 18's
    jumps last 2-30 s), so that a step ends before it is taken for a transport. At 8 s, 12 of 20 city
    episodes' steps were (docs/experiments.md, 2026-12-25)."""
    consistent_m: float = 2.0
    """... their distances from the estimate within this of each other (m): one place."""
    confirm_travel_m: float = 0.1
    """... while the odometry measures no more than this travel (m; its jitter at rest is far less)."""
    still_speed_m_s: float = 0.02
    """Below this measured speed (m/s) and ``still_speed_m_s`` rad/s the chair is still."""
    restart_sigma_theta_rad: float = 0.35
    """σ (rad) of the heading taken from the route's bearing at the restart (~20°)."""
    rejoin_factor: float = 2.0
    """The navigator rejoins within this many times the GPS jump (+ its point radius) ahead."""

    def __post_init__(self) -> None:
        for name in (
            "jump_m",
            "after_s",
            "still_s",
            "confirm_s",
            "consistent_m",
            "confirm_travel_m",
            "still_speed_m_s",
            "restart_sigma_theta_rad",
            "rejoin_factor",
        ):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"KidnapWatchConf.{name} must be > 0, got {getattr(self, name)}")
        if self.min_fixes < 1:
            raise ConfigError(f"KidnapWatchConf.min_fixes must be >= 1, got {self.min_fixes}")


class KidnapWatch:
    """``fix(t, accepted, offset_m)`` per new fix, ``odometry(odo)`` per new sample; :attr:`lost`,
    :attr:`restart_due` (module docstring)."""

    def __init__(self, conf: KidnapWatchConf):
        self.conf = conf
        self.false_alarms = 0
        """Suspicions of this episode that a near fix ended before the confirmation (GPS error steps)."""
        self.reset()

    def reset(self) -> None:
        """New episode, or just restarted: not lost, no rejection streak."""
        self.lost = False
        """The chair was carried off: the controller stops it until the restart."""
        self.jump_m = 0.0
        """The largest rejected fix's distance (m) from the estimate in the streak that declared it lost."""
        self._since: float | None = None
        self._count = 0
        self._still_since: float | None = None
        self.suspected = False
        """Lost by a far-fix streak (not the unknown start): the restart waits for the confirmation."""
        self._confirm: list[tuple[float, float, object]] = []  # (t, offset m, fix) of the far fixes at rest
        self._moved_m = 0.0  # odometry distance (m) since the confirmation started

    def fix(self, t_s: float, offset_m: float | None, fix: object = None) -> bool:
        """A new fix at ``t_s``, ``offset_m`` from the estimate (None: unknown). True when it is *far*
        (``jump_m`` or more): a kidnapping candidate the caller holds back from the localizer, whose own
        recovery would otherwise take the transport for a GPS bias change. ``fix``: the fix itself, kept
        in :attr:`confirmation` when it counts toward one."""
        c = self.conf
        if not c.enabled or (self.lost and not self.suspected):
            return False
        if self.suspected:
            return self._confirming(t_s, offset_m, fix)
        if offset_m is None or offset_m < c.jump_m:
            self._since, self._count, self.jump_m = None, 0, 0.0
            return False
        if self._since is None:
            self._since = t_s
        self._count += 1
        self.jump_m = max(self.jump_m, offset_m)
        if self._count >= c.min_fixes and t_s - self._since >= c.after_s - 1e-9:
            self.lost = self.suspected = True
            log.warning(
                "kidnapped? GPS %.1f m from the estimate for %.1f s (%d fixes): stopping to confirm at rest",
                offset_m,
                t_s - self._since,
                self._count,
            )
        return True

    def _confirming(self, t_s: float, offset_m: float | None, fix: object) -> bool:
        """A fix while suspected: a near one ends the suspicion (False: the caller uses it), a far one is held
        (True) and, taken at rest, counts toward the confirmation."""
        c = self.conf
        if offset_m is not None and offset_m < c.jump_m:
            log.warning("GPS back %.1f m from the estimate: a GPS error step, not a transport", offset_m)
            self.false_alarms += 1
            self.reset()
            return False
        if offset_m is None:
            return True
        if not self._confirm and not self.still_for(t_s, c.still_s):
            return True  # still rolling (braking): the confirmation starts at rest
        if self._moved_m > c.confirm_travel_m:
            self._confirm.clear()  # the odometry says the chair moved: start again at rest
            self._moved_m = 0.0
            return True
        self._confirm.append((t_s, offset_m, fix))
        dist = [d for _, d, _ in self._confirm]
        if max(dist) - min(dist) > c.consistent_m:
            self._confirm = self._confirm[1:]  # not one place yet: the oldest goes
        self.jump_m = max(self.jump_m, offset_m)
        return True

    @property
    def confirmation(self) -> list:
        """The fixes (as given to :meth:`fix`) of the confirmation so far: taken at rest, in one place."""
        return [f for _, _, f in self._confirm if f is not None]

    @property
    def confirmed(self) -> bool:
        """Suspected, and the far fixes at rest held one place for ``confirm_s`` (module docstring)."""
        if not self.suspected or len(self._confirm) < self.conf.min_fixes:
            return False
        return self._confirm[-1][0] - self._confirm[0][0] >= self.conf.confirm_s - 1e-9

    def odometry(self, odo: Odometry) -> None:
        """A new odometry sample: tracks how long the chair has been still, and how far it moved during a
        confirmation."""
        c = self.conf
        if self._confirm:
            self._moved_m += abs(odo.v_m_s) * odo.dt_s
        if abs(odo.v_m_s) < c.still_speed_m_s and abs(odo.omega_rad_s) < c.still_speed_m_s:
            if self._still_since is None:
                self._still_since = odo.t_s
        else:
            self._still_since = None

    def still_for(self, t_s: float, seconds: float) -> bool:
        """The odometry has measured no motion for ``seconds`` at ``t_s``."""
        return self._still_since is not None and t_s - self._still_since >= seconds - 1e-9

    def restart_due(self, t_s: float) -> bool:
        """Restart the localisation now: lost by a far-fix streak and confirmed (the chair still since), or
        lost otherwise (the unknown start) and still for ``still_s`` at ``t_s``."""
        if self.suspected:
            return self.confirmed and self._moved_m <= self.conf.confirm_travel_m
        return self.lost and self.still_for(t_s, self.conf.still_s)


__all__ = ["KidnapWatch", "KidnapWatchConf"]
