"""What the arbiter does with a curb observation: the §C.4.6 margin decision and the Den1/Den2 tracker.

:func:`margin_command` turns the chair away from an edge whose margin (MRDD right, MRDG left) is below
its allowed value; :class:`CurbTracker` carries Den1/Den2 between scans for the scenarios in which one
edge is not seen (§C.4.6 scenarios 2-4); :class:`FrontalDropDetector` finds, across scans, the drop
ahead that one scan cannot tell from pitch (a curb perpendicular to the path: an outer corner).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.perception.conf import CurbConf
from classic.perception.curbs import CurbObservation, EdgeEstimate, margins
from classic.perception.ground_fit import GroundFit
from classic.perception.scanner import ScannerGeometry

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MarginDecision:
    """§C.4.6 decision: turn left if MRDD is below its limit, right if MRDG is; yaw-rate correction."""

    direction: Literal["left", "right", "straight"]
    omega_rad_s: float
    limit_m: float


def allowed_margin_m(obs: CurbObservation, conf: CurbConf) -> float:
    """§C.4.6: the allowed MRDD/MRDG depends on the sidewalk's width (5-10 cm when it is narrow)."""
    if obs.mrdd_m is None or obs.mrdg_m is None:
        return conf.margin_max_m
    free_half = max(0.0, 0.5 * (obs.mrdd_m + obs.mrdg_m))
    return float(np.clip(conf.margin_fraction * free_half, conf.margin_min_m, conf.margin_max_m))


def margin_command(obs: CurbObservation, conf: CurbConf | None = None) -> MarginDecision:
    """§C.4.6 / §B.4: turn left when MRDD is below its limit, right when MRDG is; else keep ω.

    ω = gain x (right deficit - left deficit), saturated; both deficits (a sidewalk barely wider than
    the chair) steer away from the closer edge.
    """
    conf = conf or CurbConf()
    lim = allowed_margin_m(obs, conf)
    dd = 0.0 if obs.mrdd_m is None else max(0.0, lim - obs.mrdd_m)
    dg = 0.0 if obs.mrdg_m is None else max(0.0, lim - obs.mrdg_m)
    w_max = conf.omega_max_rad_s
    omega = float(np.clip(conf.omega_gain_rad_s_per_m * (dd - dg), -w_max, w_max))
    if omega > 0.0:
        return MarginDecision("left", omega, lim)
    if omega < 0.0:
        return MarginDecision("right", omega, lim)
    return MarginDecision("straight", 0.0, lim)


class CurbTracker:
    """Carries Den1/Den2 between scans for the scenarios that miss one (§C.4.6 scenarios 2-4).

    For a missing edge, in order of preference: (1) the measured other edge -/+ the sidewalk width last
    measured in scenario 1, if no older than ``width_hold_s`` (§C.4.6: Den1 is updated once Den2 is
    seen); (2) the last measured value, relaxing to the §B.4 default as
    ``y = y_def + (y_last - y_def) exp(-age / carry_tau_s)`` (the chair's own lateral motion is not
    modelled, hence the decay); (3) the scan's own default. Never beyond the scan's known-clear bound.
    """

    def __init__(self, geometry: ScannerGeometry | None = None, conf: CurbConf | None = None):
        self.geom = geometry or ScannerGeometry()
        self.conf = conf or CurbConf()
        self.reset()

    def reset(self) -> None:
        self._last: dict[int, tuple[float, float]] = {}
        self._width: tuple[float, float] | None = None

    @property
    def width_m(self) -> float | None:
        """The sidewalk width (Den2 - Den1) last measured in scenario 1."""
        return None if self._width is None else self._width[0]

    def update(self, obs: CurbObservation) -> CurbObservation:
        conf, t = self.conf, obs.t_s
        dens = {1: obs.den1, 2: obs.den2}
        for side, den in dens.items():
            if den.source == "measured":
                self._last[side] = (float(den.y_m), t)
        if obs.den1.source == "measured" and obs.den2.source == "measured":
            self._width = (float(obs.den2.y_m - obs.den1.y_m), t)
        defaults = {
            1: -abs(float(self.geom.ground_lateral_m(math.radians(conf.den1_default_deg)))),
            2: abs(float(self.geom.ground_lateral_m(math.radians(conf.den2_default_deg)))),
        }
        out = dict(dens)
        for side, den in dens.items():
            if den.source == "measured":
                continue
            sign, other = (-1.0, dens[2]) if side == 1 else (1.0, dens[1])
            y = den.y_m
            fresh = self._width is not None and t - self._width[1] <= conf.width_hold_s
            if fresh and other.source == "measured":
                y = other.y_m + sign * self._width[0]
            elif side in self._last:
                y_last, t_last = self._last[side]
                w = math.exp(-max(0.0, t - t_last) / conf.carry_tau_s)
                y = defaults[side] + (y_last - defaults[side]) * w
            bound = obs.bounds_m[0 if side == 1 else 1]
            out[side] = dataclasses.replace(den, y_m=sign * min(abs(y), bound))
        mrdd, mrdg = margins(out[1].y_m, out[2].y_m, self.geom)
        return dataclasses.replace(obs, den1=out[1], den2=out[2], mrdd_m=mrdd, mrdg_m=mrdg)


@dataclass(frozen=True)
class FrontalDrop:
    """A drop ahead spanning the whole scan (the edge of a street across the path), or none."""

    active: bool
    drop_m: float
    """How far the ground beyond the edge lies below the chair's level (m, > 0; 0 when inactive)."""
    distance_m: float
    """Upper bound of the forward distance from the axle to the edge (m; inf when inactive)."""


class FrontalDropDetector:
    """A frontal drop from the fitted ground line over consecutive scans (fed ``ground`` + odometry).

    One scan cannot tell a level change spanning the whole scan from the chair's pitch: the ground fit
    absorbs it (``GroundFit.offset_m`` < 0, see classic.perception.curbs). But a chair on level ground cannot pitch
    abruptly: its pitch changes only when its wheels reach a slope, ``look-ahead`` = forward_m + R cos α
    (2.19 m) after the scan line did. So the offset falling by more than ``drop_threshold_m`` within
    ``frontal_window_m`` of scan-line travel (odometry distance + look-ahead x |heading change|: turning
    in place sweeps the line too), to below ``-drop_threshold_m``, means the scan line crossed an edge
    while the chair stayed level. Not flagged (the opposite cases): a slope ahead (a 1:12 curb-cut ramp
    lowers the offset by 1/12 per metre of travel, 0.029 m over the window); the scan line going up a
    ramp (offset rises); the chair itself pitching where its wheels reach a level change that the scan
    line saw ``look-ahead`` metres of odometry earlier (± ``pitch_window_m``: castors ahead of the axle):
    nose-up at the foot of an up-ramp (the flat top beyond then reads lower), nose-up at the bottom of a
    down-ramp; noise (below the threshold).

    A fall that passes the window test must also be *abrupt*: some earlier scan (within ``history_m`` of
    scan-line travel) lies more than ``drop_threshold_m`` above the new offset, and the offset fell from
    it faster than a slope of ``ramp_slope_max`` makes it fall per metre of scan-line travel,
    ``m tan α / (tan α − m)`` (the scan line slides down a slope: 1:12 reads 0.123 /m, 1:8 0.242 /m). A
    down-ramp's offset falls steadily from its top, then the fit can jump to the street once most beams
    see it (the scan line crossing a city curb cut, whose sides are cut to the street: -0.070 -> -0.096 m
    in one scan, measured); over the 0.35 m window that passed the threshold and a 1:12.5 cut held the
    chair ~58 s (city seed 1) before this rule, while from every scan 4 cm above it the fall is < 0.19 /m.
    A curb's step falls within one or two scans (a 5 cm step at 0.8 m/s: >= 0.29 /m).

    While active the edge lies between the previous and the current scan line, at most the look-ahead
    ahead at detection, less every metre driven since (a conservative bound: ``distance_m``). It ends
    when the fitted ground is back at the chair's level (the chair turned away from the edge or backed
    off), or when the ground is seen to be continuous: the chair's wheels have reached a level change
    the scan line saw before (``pitch_window_m`` about the look-ahead, as for detection) and the offset
    has risen back by half the threshold or more — the chair pitches onto the slope it was held before
    (a steep ramp); short of a real curb its wheels never reach the edge while held. A scan without a
    ground fit (``GroundFit.source`` "nominal") is ignored: it neither raises nor ends a hold.
    """

    ramp_slope_max: float = 1.0 / 8.0
    """Steepest slope (rise / run) whose steady fall is never read as a step (1:8; city ramps are 1:8-1:15,
    wheelchair ramps <= 1:12)."""
    history_m: float = 3.0
    """Scan-line travel (m) of past offsets a fall is measured from."""

    pitch_window_m: float = 0.6
    """Half-width (m of odometry) of the stretch where a level change seen by the scan line is reached by
    the chair's wheels (castor-to-axle distance plus slack)."""

    def __init__(self, geometry: ScannerGeometry | None = None, conf: CurbConf | None = None):
        self.geom = geometry or ScannerGeometry()
        self.conf = conf or CurbConf()
        self.reset()

    @property
    def look_ahead_m(self) -> float:
        """Forward distance (m) from the axle to where the scan line meets the chair's level ground."""
        return self.geom.forward_m + self.geom.reference_range_m * math.cos(self.geom.tilt_rad)

    def reset(self) -> None:
        self._s = 0.0  # scan-line travel (m)
        self._odo = 0.0  # the wheels' advance along the track (m, signed)
        self._recent: collections.deque[tuple[float, float]] = collections.deque(maxlen=64)
        self._seen: collections.deque[tuple[float, float]] = collections.deque(maxlen=400)  # (odo, offset)
        self._profile: collections.deque[tuple[float, float]] = collections.deque(maxlen=400)  # (s, offset)
        self._active = False
        self._drop = 0.0
        self._distance = math.inf

    @property
    def step_rate_per_m(self) -> float:
        """Offset fall per metre of scan-line travel on a ``ramp_slope_max`` slope: faster is a step."""
        t, m = math.tan(self.geom.tilt_rad), self.ramp_slope_max
        return m * t / (t - m) if m < t else math.inf

    @property
    def state(self) -> FrontalDrop:
        return FrontalDrop(
            self._active, self._drop if self._active else 0.0, self._distance if self._active else math.inf
        )

    def update(self, ground: GroundFit, travel_m: float, turn_rad: float, advance_m: float) -> FrontalDrop:
        """One scan: its ground fit, the distance driven (m, path length) and heading change (rad) since
        the last one, and the signed advance (m, forward +). Where the wheels are along the track (for
        "the wheels have reached a level change the scan line saw") follows the advance: a held chair's
        wheel jitter (path length adding up while it stands) or backing off does not carry the wheels
        forward onto the level change (tests/test_curbs.py)."""
        if not (math.isfinite(travel_m) and math.isfinite(turn_rad) and math.isfinite(advance_m)):
            raise ValueError(
                f"travel_m, turn_rad and advance_m must be finite, got {travel_m!r}, {turn_rad!r}, {advance_m!r}"
            )
        conf = self.conf
        thr = conf.drop_threshold_m
        self._s += abs(travel_m) + self.look_ahead_m * abs(turn_rad)
        self._odo += advance_m
        z = float(ground.offset_m)
        if ground.source != "fit":  # no ground line in this scan: it tells nothing (a hold stays)
            if self._active:
                self._distance = max(0.0, self._distance - abs(travel_m))
            return self.state
        while self._profile and self._s - self._profile[0][0] > self.history_m:
            self._profile.popleft()
        if self._active:
            self._distance = max(0.0, self._distance - abs(travel_m))
            if z >= -thr:  # the scan line sees the chair's level again
                log.info("frontal drop cleared (ground offset %.3f m)", z)
                self._active = False
                self._recent.clear()
            elif z >= -self._drop + 0.5 * thr and self._pitch_explained():
                log.info(
                    "frontal drop cleared: continuous ground (offset %.3f m, back up from %.3f m while "
                    "the wheels reach the level change seen)",
                    z,
                    -self._drop,
                )
                self._active = False
                self._recent.clear()
            else:
                self._drop = max(self._drop, -z)
            self._seen.append((self._odo, z))
        if not self._active:
            while self._recent and self._s - self._recent[0][0] > conf.frontal_window_m:
                self._recent.popleft()
            before = max([0.0 if not self._recent else -math.inf, *(o for _, o in self._recent)])
            if z < -thr and before - z > thr and not self._pitch_explained() and self._abrupt(z):
                self._active, self._drop, self._distance = True, -z, self.look_ahead_m
                log.info(
                    "frontal drop: ground offset %.3f -> %.3f m within %.2f m of scan-line travel",
                    before,
                    z,
                    conf.frontal_window_m,
                )
                self._recent.clear()
            else:
                self._recent.append((self._s, z))
                self._seen.append((self._odo, z))
        self._profile.append((self._s, z))
        return self.state

    def _abrupt(self, z: float) -> bool:
        """Some past offset lies more than the threshold above ``z`` and the ground fell from it faster
        than a ``ramp_slope_max`` slope can make it (see the class docstring); True without a history."""
        if not self._profile:
            return True
        thr, rate_max = self.conf.drop_threshold_m, self.step_rate_per_m
        for s_j, z_j in self._profile:
            run = self._s - s_j
            if z_j - z > thr and (run <= 0.0 or (z_j - z) / run > rate_max):
                return True
        log.debug("gradual fall to %.3f m (no faster than %.3f /m): a slope, not a step", z, rate_max)
        return False

    def _pitch_explained(self) -> bool:
        """True when the scan line saw a level change (> half the threshold) where the wheels are now."""
        here = self._odo - self.look_ahead_m
        zs = [z for s, z in self._seen if abs(s - here) <= self.pitch_window_m]
        return len(zs) >= 2 and max(zs) - min(zs) > 0.5 * self.conf.drop_threshold_m


def frontal_view(obs: CurbObservation, drop: FrontalDrop, conf: CurbConf) -> CurbObservation:
    """The observation of a scan whose ground fit settled on the level beyond a frontal drop.

    Its fitted ground is the lower level, so the chair's own level reads as a rise: positive obstacles no
    higher than the drop (+ the rise threshold) are that level, not obstacles, and are removed; negative
    ones lie below the level beyond the drop (the chair stops before that anyway) and are removed too;
    its Den1/Den2 were searched against the wrong ground and become unknown (margins None). The drop
    itself is ``nearest_ahead_m``.
    """
    if not drop.active:
        return obs
    positive = tuple(o for o in obs.positive if o.height_m > drop.drop_m + conf.rise_threshold_m)
    unknown = EdgeEstimate(None, None)
    return dataclasses.replace(
        obs,
        positive=positive,
        negative=(),
        den1=unknown,
        den2=unknown,
        mrdd_m=None,
        mrdg_m=None,
        scenario=4,
        nearest_ahead_m=drop.distance_m,
    )
