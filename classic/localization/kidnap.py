"""Kidnapping detection (§3.7.2): the chair was carried somewhere else (a bus, a lift, a helper).

The wheels saw nothing, so the odometry still believes the old pose, and the GPS disagrees with it:
every fix lands far outside the χ² gate. :class:`KidnapWatch` declares the chair *lost* when every fix
for ``after_s`` seconds (at least ``min_fixes`` of them) was at least ``jump_m`` metres from the estimate
(bias-corrected). Such far fixes are held back from the localizer while the streak lasts (its own
recovery, after ``LocalizerConf.recover_after_s`` of rejections, would re-take the bias and absorb the
transport); a nearer fix ends the streak. A GPS error step of ``jump_m`` or more lasting ``after_s`` is
therefore also treated as a transport (stop, restart from GPS). Once lost, the controller stops the
chair; when the odometry has been still for ``still_s`` (the chair at rest where it was set down) the
watch asks for the restart: the position from the latest fix (the localizer's ``restart_from_gps``),
the heading from the route's bearing there (σ ``restart_sigma_theta_rad``), the navigator rejoining
the route at the nearest point ahead.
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
    still_speed_m_s: float = 0.02
    """Below this measured speed (m/s) and ``still_speed_m_s`` rad/s the chair is still."""
    restart_sigma_theta_rad: float = 0.35
    """σ (rad) of the heading taken from the route's bearing at the restart (~20°)."""
    rejoin_factor: float = 2.0
    """The navigator rejoins within this many times the GPS jump (+ its point radius) ahead."""

    def __post_init__(self) -> None:
        for name in ("jump_m", "after_s", "still_s", "still_speed_m_s", "restart_sigma_theta_rad", "rejoin_factor"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"KidnapWatchConf.{name} must be > 0, got {getattr(self, name)}")
        if self.min_fixes < 1:
            raise ConfigError(f"KidnapWatchConf.min_fixes must be >= 1, got {self.min_fixes}")


class KidnapWatch:
    """``fix(t, accepted, offset_m)`` per new fix, ``odometry(odo)`` per new sample; :attr:`lost`,
    :attr:`restart_due` (module docstring)."""

    def __init__(self, conf: KidnapWatchConf):
        self.conf = conf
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

    def fix(self, t_s: float, offset_m: float | None) -> bool:
        """A new fix at ``t_s``, ``offset_m`` from the estimate (None: unknown). True when it is *far*
        (``jump_m`` or more): a kidnapping candidate the caller holds back from the localizer, whose own
        recovery would otherwise take the transport for a GPS bias change."""
        c = self.conf
        if not c.enabled or self.lost:
            return False
        if offset_m is None or offset_m < c.jump_m:
            self._since, self._count, self.jump_m = None, 0, 0.0
            return False
        if self._since is None:
            self._since = t_s
        self._count += 1
        self.jump_m = max(self.jump_m, offset_m)
        if self._count >= c.min_fixes and t_s - self._since >= c.after_s - 1e-9:
            self.lost = True
            log.warning(
                "kidnapped? GPS %.1f m from the estimate for %.1f s (%d fixes): stopping to restart",
                offset_m,
                t_s - self._since,
                self._count,
            )
        return True

    def odometry(self, odo: Odometry) -> None:
        """A new odometry sample: tracks how long the chair has been still while lost."""
        c = self.conf
        if abs(odo.v_m_s) < c.still_speed_m_s and abs(odo.omega_rad_s) < c.still_speed_m_s:
            if self._still_since is None:
                self._still_since = odo.t_s
        else:
            self._still_since = None

    def still_for(self, t_s: float, seconds: float) -> bool:
        """The odometry has measured no motion for ``seconds`` at ``t_s``."""
        return self._still_since is not None and t_s - self._still_since >= seconds - 1e-9

    def restart_due(self, t_s: float) -> bool:
        """Lost, and still for ``still_s`` at ``t_s``: restart the localisation now."""
        return self.lost and self.still_for(t_s, self.conf.still_s)


__all__ = ["KidnapWatch", "KidnapWatchConf"]
