"""Curb (Den1/Den2) and obstacle detection from one tilted-laser scan (App. C.2, §C.4.5-C.4.6, §B.4).

Geometry (§C.2.3-C.2.6). The flat ground is a line ``u cos ψ + v sin ψ = D`` in the scan plane
(in-plane u = r cos β forward-down, v = r sin β = body y, β = φ - 90°), fitted robustly to the ROI
beams by :func:`classic.perception.ground_fit.fit_ground`.
Each beam's height above that ground is then exact geometry (H = the mount's height above it):

    z_i = H (1 - r_i / R_i),   R_i = D / cos(β_i - ψ)  the beam's expected ground range.

A height threshold Δz thus is the per-beam range jump ΔR_i = Δz R_i / h, nominally Δz / (sin α sin φ):
§C.2.3's "R2 > R" (negative obstacle, a drop: 10 cm reads 1.80 -> 2.20 m at 90°) and §C.2.4's
"R2 < R" (positive obstacle: a pole, a wall). Range noise σ becomes height noise σ h / R (≈ σ / 4).

Edges. Walking outward from 90°, a run of off-level beams after which sidewalk-level ground does not
resume within ``edge_resume_m`` is an edge; otherwise it is an obstacle (hole, pole). A drop edge is
a dénivellation (Den1 right, Den2 left); a rising edge (a wall) is not, but bounds the estimate.
Beams beyond a local step of ``drop_threshold_m``, or ``sunk_threshold_m`` below the chair's own plane,
are negative whatever the fitted line says (:mod:`classic.perception.curb_steps`).
Den1 is searched in the ROI 60-90°, then 0-89° (scenario 3's scan); Den2 in the ROI 90-120°, then up to
30° past the mirror of Den1's angle (scenario 2). Missing edges take the §B.4 defaults (Den1 ~65°,
Den2 ~120°, as the lateral point where those beams meet the ground), never beyond an observed
boundary; :class:`classic.perception.curb_margins.CurbTracker` carries values between scans. Limitation: a
level change spanning the whole scan (a curb perpendicular to the path, a curb-cut ramp ahead) cannot
be told from pitch in one scan; within ``max_pitch_rad`` it is absorbed by the fit and reported as
``ground.offset_m``. The same holds when obstacles hide the ground ahead and only a lower level shows
in the corridor. Across scans it can be told apart (a chair on level ground cannot pitch while its
wheels have not reached the slope): :class:`classic.perception.curb_margins.FrontalDropDetector` flags the
offset falling abruptly (per metre of scan-line travel) below the chair's level.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.errors import WheelnavError
from classic.perception.conf import CurbConf
from classic.perception.curb_steps import fitted_ground_below_chair, sunk_below_chair
from classic.perception.edge_kernel import first_edge_run, run_stats
from classic.perception.ground_fit import GroundFit, _median, _run_bounds, fit_ground
from classic.perception.ground_fit import _ground_from_line as _ground_from_line  # re-exports for tests
from classic.perception.ground_fit import _main_run as _main_run
from classic.perception.ground_fit import _tls_line as _tls_line
from classic.perception.scanner import ScannerGeometry
from classic.perception.step_kernel import step_drops
from classic.types import LaserScan

EdgeSource = Literal["measured", "estimated", "provisional"]


class CurbError(WheelnavError):
    """A laser scan cannot be analysed (empty, non-increasing angles, negative ranges)."""


@dataclass(frozen=True)
class Obstacle:
    """A run of off-level beams: negative (below ground, §C.2.3) or positive (above, §C.2.4)."""

    kind: Literal["negative", "positive"]
    first_beam: int
    last_beam: int
    x_m: float
    y_m: float
    """Hazard point nearest the chair's axis (body frame): where the ground ends, or the hit surface."""
    range_m: float
    height_m: float
    """Extreme height of the run above the ground (< 0 for negative; -inf when no beam returned)."""
    range_jump_m: float
    """Largest |measured - expected ground range| over the run (the §C.2.3 ΔR)."""
    lateral_min_m: float
    lateral_max_m: float
    edge: bool
    """True if ground does not resume beyond it: a sidewalk edge rather than a hole or pole."""
    unknown: bool = False
    """Every beam of the run is invalid (NaN): an unknown region, a hazard but not a measured drop (an
    unknown run that ground does not follow bounds the curb estimates, as a wall, and is no Den1/Den2)."""
    drop_side: int = 0
    """Body-y side of an edge's lower level: -1 the walk outward to the right found it (the drop lies
    right of ``lateral_max_m``), +1 the left walk (left of ``lateral_min_m``), 0 both or neither (a drop
    across the whole scan, a hole, a pole). An edge seen at an angle can cross the chair's axis: its
    extent's centre then lies on the safe side, and only this says which side the ground ends on."""


@dataclass(frozen=True)
class EdgeEstimate:
    """Den1 (right) or Den2 (left): lateral position (m, body y at the scan line) and how it was obtained."""

    y_m: float | None
    source: EdgeSource | None
    beam: int | None = None
    drop_m: float | None = None
    """Measured depth of the level below the edge (m)."""
    in_roi: bool = False


@dataclass(frozen=True)
class CurbObservation:
    """Everything one scan says about the sidewalk (§C.4.6)."""

    t_s: float
    den1: EdgeEstimate
    den2: EdgeEstimate
    mrdd_m: float | None
    """Right margin: from the chair's right side to Den1."""
    mrdg_m: float | None
    """Left margin: from the chair's left side to Den2."""
    scenario: int
    """1 both edges measured, 2 no Den2, 3 no Den1, 4 neither."""
    negative: tuple[Obstacle, ...]
    positive: tuple[Obstacle, ...]
    nearest_ahead_m: float | None
    """Forward distance from the axle to the nearest obstacle in the chair's corridor, None if none."""
    ground: GroundFit
    heights_m: np.ndarray = dataclasses.field(repr=False, default_factory=lambda: np.zeros(0))
    """Per-beam height above the fitted ground (NaN for no return)."""
    bounds_m: tuple[float, float] = (math.inf, math.inf)
    """Known-clear lateral extent (right, left), positive magnitudes: no edge estimate lies beyond."""
    unknown_roi_beams: int = 0
    """ROI beams whose range is invalid (NaN, classic.types.LaserScan): unknown, never ground."""
    roi_beams: int = 0


def _drop_side(o: Obstacle, right: set, left: set) -> int:
    """Obstacle.drop_side of an edge run: which outward walk (right, left or both) ended on it."""
    run = (o.first_beam, o.last_beam)
    return (run in left) - (run in right) if o.kind == "negative" else 0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the True runs of a 1-D boolean array."""
    s, e = _run_bounds(mask)
    return list(zip(s.tolist(), e.tolist(), strict=True))


def margins(den1_y: float | None, den2_y: float | None, geom: ScannerGeometry):
    """(MRDD, MRDG) in metres from the chair's sides to Den1 (right, y < 0) and Den2 (left)."""
    mrdd = None if den1_y is None else -den1_y - geom.half_width_m
    mrdg = None if den2_y is None else den2_y - geom.half_width_m
    return mrdd, mrdg


class CurbDetector:
    """Per-scan analysis: ``detect(scan) -> CurbObservation``. Its only state is a cache of the beam
    angles' constants (directions, ROI), which does not change the result."""

    def __init__(self, geometry: ScannerGeometry | None = None, conf: CurbConf | None = None):
        self.geom = geometry or ScannerGeometry()
        self.conf = conf or CurbConf()
        self._beams: tuple | None = None
        self._mount = np.array([self.geom.forward_m, 0.0, self.geom.height_m])
        self._y_default = tuple(
            abs(float(self.geom.ground_lateral_m(math.radians(d))))
            for d in (self.conf.den1_default_deg, self.conf.den2_default_deg)
        )

    def _beam_table(self, ang: np.ndarray) -> tuple:
        """(cos β, sin β, degrees, ROI mask, body directions (N, 3), index of 90°) of these angles, cached."""
        cached = self._beams
        if cached is not None and cached[0].tobytes() == ang.tobytes():  # (cheaper than np.array_equal)
            return cached[1:]
        if np.any(np.diff(ang) <= 0.0):
            raise CurbError("laser scan needs >= 3 beams with strictly increasing angles")
        beta = ang - math.pi / 2
        deg = np.degrees(ang)
        roi = (deg >= self.conf.roi_deg[0]) & (deg <= self.conf.roi_deg[1])
        table = (
            np.cos(beta),
            np.sin(beta),
            deg,
            roi,
            self.geom.directions_body(ang),
            int(np.argmin(np.abs(ang - math.pi / 2))),
        )
        self._beams = (ang.copy(), *table)
        return table

    def detect(self, scan: LaserScan) -> CurbObservation:
        geom, conf = self.geom, self.conf
        ang = np.asarray(scan.angles_rad, dtype=float)
        r = np.asarray(scan.ranges_m, dtype=float)
        if ang.ndim != 1 or len(ang) < 3 or r.shape != ang.shape:
            raise CurbError("laser scan needs >= 3 beams with strictly increasing angles, one range each")
        cosb0, sinb0, deg, roi, dirs, i90 = self._beam_table(ang)
        if (r < 0.0).any():
            raise CurbError("laser scan has negative ranges")
        max_r = min(scan.max_range_m, geom.max_range_m)
        valid = np.isfinite(r) & (r < max_r * (1.0 - 1e-6)) & (r > 0.0)
        unknown = np.isnan(r)  # invalid beams: never ground; in runs where ground was expected, hazards
        rv = np.where(valid, r, 0.0)
        u, v = rv * cosb0, rv * sinb0
        g = fit_ground(u, v, valid, roi, geom, conf)
        cosb = cosb0 * math.cos(g.psi_rad) + sinb0 * math.sin(g.psi_rad)  # cos(β - ψ)
        expected = np.full(len(r), np.inf)
        np.divide(g.dist_m, cosb, out=expected, where=cosb > 1e-9)
        heights = np.where(valid, g.mount_height_m * (1.0 - rv / expected), np.nan)
        cls = np.zeros(len(r), dtype=np.int8)  # 0 ground, -1 below, +1 above, 2 unknown
        below = valid & (heights <= -conf.drop_threshold_m)
        cls[below] = -1
        cls[valid & (heights >= conf.rise_threshold_m)] = 1
        cls[valid & (cls == 0) & (np.abs(heights) > g.band_m)] = 2  # between the ground band and a threshold
        noret = ~valid
        deep = noret & (expected < 0.95 * max_r)
        cls[noret] = 2
        for a, b in _runs(deep) if deep.any() else ():
            if b - a + 1 >= conf.noreturn_min_beams:
                cls[a : b + 1] = -1
        cls[below] = -1  # a deep run next to real drops joins them
        z_chair = np.where(valid, geom.height_m - u * math.sin(geom.tilt_rad), np.nan)
        stepped, level, below_chair = step_drops(heights, z_chair, v, valid, i90, conf)
        if below_chair and g.offset_m <= -conf.drop_threshold_m:
            low = fitted_ground_below_chair(heights, z_chair, valid, stepped, i90, conf)
            stepped, level = stepped | low, np.where(low, z_chair, level)
        sunk = sunk_below_chair(heights, z_chair, valid, stepped, i90, conf)
        stepped, level = stepped | sunk, np.where(sunk, z_chair, level)
        cls[stepped] = -1
        # depth of the stepped beams: measured at the step (the fitted line may tilt against that surface)
        eff = np.where(stepped, np.fmin(heights, level), heights)
        # hazard points: the ground's end for negative beams, the hit surface for positive ones
        land_t = np.where(np.isfinite(expected), expected, max_r)
        land = dirs * land_t[:, None] + self._mount
        hit = dirs * np.where(valid, r, land_t)[:, None] + self._mount
        neg = cls == -1
        haz = np.where((neg & ~(stepped & (r < land_t)))[:, None], land, hit)
        obstacles = self._obstacles(cls, eff, r, expected, valid, haz, unknown)
        right = self._side(np.arange(i90, -1, -1), cls, eff, haz, land, hit, valid, obstacles, unknown)
        left = self._side(np.arange(i90, len(ang)), cls, eff, haz, land, hit, valid, obstacles, unknown)
        edges = right[2] | left[2]
        obstacles = [
            dataclasses.replace(o, edge=True, drop_side=_drop_side(o, right[2], left[2]))
            if (o.first_beam, o.last_beam) in edges
            else o
            for o in obstacles
        ]
        den1, den2, bounds = self._scenario(deg, right, left)
        scenario = {(True, True): 1, (True, False): 2, (False, True): 3, (False, False): 4}[
            (den1.source == "measured", den2.source == "measured")
        ]
        corridor = geom.half_width_m + conf.corridor_margin_m
        ahead = (neg | (cls == 1)) & (np.abs(haz[:, 1]) <= corridor)
        mrdd, mrdg = margins(den1.y_m, den2.y_m, geom)
        return CurbObservation(
            t_s=scan.t_s,
            den1=den1,
            den2=den2,
            mrdd_m=mrdd,
            mrdg_m=mrdg,
            scenario=scenario,
            negative=tuple(o for o in obstacles if o.kind == "negative"),
            positive=tuple(o for o in obstacles if o.kind == "positive"),
            nearest_ahead_m=float(haz[ahead, 0].min()) if ahead.any() else None,
            ground=g,
            heights_m=heights,
            bounds_m=bounds,
            unknown_roi_beams=int(np.count_nonzero(unknown & roi)),
            roi_beams=int(np.count_nonzero(roi)),
        )

    def _obstacles(self, cls, heights, r, expected, valid, haz, unknown) -> list[Obstacle]:
        """The runs of negative and positive beams as :class:`Obstacle` (edge False), by first beam; their
        figures from :func:`classic.perception.edge_kernel.run_stats`."""
        out = []
        ay = np.ascontiguousarray(haz[:, 1])  # once for both kinds (the kernel takes contiguous arrays)
        for sign, kind in ((-1, "negative"), (1, "positive")):
            stats = run_stats(cls, sign, heights, r, expected, valid, ay, unknown)
            for a, b, near, ext, jump, lo, hi, unk in zip(*(x.tolist() for x in stats), strict=True):
                hx, hy = float(haz[near, 0]), float(haz[near, 1])
                out.append(Obstacle(kind, a, b, hx, hy, float(r[near]), ext, jump, lo, hi, False, unknown=unk))
        return sorted(out, key=lambda o: o.first_beam)

    def _side(self, order, cls, heights, haz, land, hit, valid, obstacles, unknown):
        """Walk outward from 90°: (edge (beam, |y|, kind, depth) or None, last ground |y|, edge runs).

        Each run of off-level beams (``order`` positions k..m-1) is an edge unless sidewalk-level ground
        resumes beyond it within ``edge_resume_m``; the first edge ends the walk. Its kind: ``drop``,
        ``wall``, or ``unknown`` for a run of invalid beams only (it bounds the estimate, as a wall)."""
        conf = self.conf
        c = cls[order]
        ay_land = np.abs(land[order, 1])
        ay_haz = np.abs(haz[order, 1])
        ground = c == 0
        gpos = ground.nonzero()[0]
        k, last = first_edge_run((c == -1) | (c == 1), ground, ay_land, ay_haz, conf.edge_resume_m, conf.resume_beams)
        if k >= 0:
            m = last + 1
            j = int(np.searchsorted(gpos, k)) - 1
            kg = int(gpos[j]) if j >= 0 else -1  # position of the last sidewalk-level beam before the run
            # the edge lies between where the last ground beam and the next one meet the ground;
            # a beam that hit the curb face or the wall inside that bracket gives it directly
            a = order[max(kg, 0)]
            b = order[kg + 1] if kg + 1 < len(order) else a
            lo, hi = sorted((abs(land[a, 1]), abs(land[b, 1])))
            mid = order[kg + 1 : m]
            y_hit = np.abs(hit[mid, 1])
            face = valid[mid] & (y_hit >= lo) & (y_hit <= hi)
            y = float(y_hit[face].min()) if face.any() else 0.5 * (lo + hi)
            b_lo, b_hi = sorted((int(order[k]), int(order[last])))
            runs = {(o.first_beam, o.last_beam) for o in obstacles if o.first_beam <= b_hi and o.last_beam >= b_lo}
            hv = heights[order[k:m]]
            hv = hv[np.isfinite(hv)]
            depth = -_median(hv) if c[k] == -1 and len(hv) else None
            kind = "unknown" if unknown[order[k:m]].all() else "drop" if c[k] == -1 else "wall"
            return (
                (int(order[k]), y, kind, depth),
                (float(ay_land[kg]) if kg >= 0 else 0.0),
                runs,
            )
        return None, (float(ay_land[gpos[-1]]) if len(gpos) else 0.0), set()

    def _scenario(self, deg, right, left):
        """§C.4.6 search windows and §B.4 defaults: (den1, den2, known-clear bounds)."""
        conf = self.conf
        (e1, g1, _), (e2, g2, _) = right, left
        bound1 = e1[1] if e1 else g1
        bound2 = e2[1] if e2 else g2
        den1 = None
        if e1 and e1[2] == "drop":
            den1 = EdgeEstimate(-e1[1], "measured", e1[0], e1[3], bool(deg[e1[0]] >= conf.roi_deg[0]))
        limit2 = conf.roi_deg[1] + conf.den2_extend_deg
        if den1 is not None:
            limit2 = max(conf.roi_deg[1], 180.0 - deg[den1.beam] + conf.den2_extend_deg)
        den2 = None
        if e2 and e2[2] == "drop" and deg[e2[0]] <= limit2:
            den2 = EdgeEstimate(e2[1], "measured", e2[0], e2[3], bool(deg[e2[0]] <= conf.roi_deg[1]))
        y_def1, y_def2 = self._y_default
        if den1 is None:
            den1 = EdgeEstimate(-min(y_def1, bound1), "provisional" if den2 else "estimated")
        if den2 is None:
            den2 = EdgeEstimate(min(y_def2, bound2), "estimated")
        return den1, den2, (float(bound1), float(bound2))
