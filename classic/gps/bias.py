"""Initial-bias subtraction (§2.18.2): the GPS fix taken where the chair's position is known holds the
receiver's bias; later fixes, projected into the local frame (§2.18.1), have it subtracted. The anchor
is re-taken at least every 30 minutes (``BiasConf.refresh_s``).

Local frame: ENU metres about the route datum (any object with ``to_local(lat_deg, lon_deg)``, e.g.
:class:`classic.gps.geo.EnuFrame`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from classic.errors import WheelnavError
from classic.types import GpsFix

# The logger keeps its pre-split name so log configuration, filters and log lines stay unchanged.
log = logging.getLogger("classic.localization")


class LocalizationError(WheelnavError):
    """A localiser was used in a way its inputs do not allow (e.g. projecting before the bias anchor)."""


class LocalFrame(Protocol):
    """What the localiser needs of a frame (classic.gps.geo.EnuFrame): geodetic -> local metres."""

    def to_local(self, lat_deg, lon_deg): ...


@dataclass(frozen=True)
class BiasConf:
    """Initial-bias subtraction (§2.18.2)."""

    refresh_s: float = 1800.0
    """Bias anchor lifetime: the thesis re-takes the bias point at least every 30 minutes."""
    on_stale: Literal["warn", "keep", "drop"] = "warn"
    """After ``refresh_s`` without a new anchor: log a warning once, silently keep, or drop fixes."""

    def __post_init__(self) -> None:
        if not self.refresh_s > 0:
            raise ValueError(f"refresh_s must be > 0, got {self.refresh_s}")


class BiasSubtractor:
    """§2.18.2: the fix taken where the chair's position is known holds the GPS bias; subtract it.

    ``anchor(fix, known_xy)`` takes bias = projected fix - known position; ``project(fix)`` returns the
    fix in the local frame minus that bias. The anchor goes stale after ``conf.refresh_s`` (30 min).
    """

    def __init__(self, frame: LocalFrame, conf: BiasConf | None = None) -> None:
        self.frame = frame
        self.conf = conf or BiasConf()
        self.bias_xy: np.ndarray | None = None
        self.anchor_t_s: float | None = None
        self._warned = False

    def raw(self, fix: GpsFix) -> np.ndarray | None:
        """The fix projected into the local frame, bias not removed; ``None`` without a fix."""
        if not fix.has_fix:
            return None
        x, y = self.frame.to_local(fix.lat_deg, fix.lon_deg)
        return np.array([float(x), float(y)])

    def anchor(self, fix: GpsFix, known_xy=(0.0, 0.0)) -> np.ndarray:
        """Take the bias from ``fix`` received at the known position ``known_xy`` (m); returns it."""
        z = self.raw(fix)
        if z is None:
            raise LocalizationError("cannot anchor the GPS bias on a fix without a position")
        self.bias_xy = z - np.asarray(known_xy, float)
        self.anchor_t_s = fix.t_s
        self._warned = False
        log.info("GPS bias anchored at t=%.1f s: (%.2f, %.2f) m", fix.t_s, *self.bias_xy)
        return self.bias_xy.copy()

    def is_stale(self, t_s: float) -> bool:
        """True when the anchor is older than ``refresh_s`` (or missing): time to re-anchor."""
        return self.anchor_t_s is None or t_s - self.anchor_t_s > self.conf.refresh_s

    def project(self, fix: GpsFix) -> np.ndarray | None:
        """Local position (m) of ``fix`` with the anchored bias subtracted; ``None`` without a fix."""
        if self.bias_xy is None:
            raise LocalizationError("GPS bias not anchored: call anchor(fix, known_xy) at a known point")
        z = self.raw(fix)
        if z is None:
            return None
        if self.is_stale(fix.t_s):
            if self.conf.on_stale == "drop":
                return None
            if self.conf.on_stale == "warn" and not self._warned:
                log.warning(
                    "GPS bias anchor is %.0f s old (refresh every %.0f s): re-anchor at a known point",
                    fix.t_s - self.anchor_t_s,
                    self.conf.refresh_s,
                )
                self._warned = True
        return z - self.bias_xy


__all__ = ["BiasConf", "BiasSubtractor", "LocalFrame", "LocalizationError"]
