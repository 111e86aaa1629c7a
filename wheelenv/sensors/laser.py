"""The tilted 2D laser of App. C: a SICK-LMS-like scanner pitched down by α, cast with one pybullet batch.

Geometry (§C.2.3-C.2.6). The scanner sweeps 0-180° at 1° (181 beams, SICK convention as in
:class:`classic.types.LaserScan`: beam 0 right, 90 straight ahead, 180 left). Its scan plane is pitched
down by α about the chair's lateral axis, so beam φ has, in the chair's body frame (x forward, y left,
z up) and with β = φ - 90°, the unit direction ``(cos β cos α, sin β, -cos β sin α)``.

On flat ground lying ``h + Δz`` below the mount, beam φ returns the range

    r(φ) = (h + Δz) / (sin α · sin φ)                     (expected_range_flat)

and every beam lands on the same line ``(h + Δz)·cot α`` ahead of the mount. A drop of Δz (a curb, a
negative obstacle, §C.2.3) therefore lengthens the beams that pass the edge by ``Δz / (sin α sin φ)``
(R2 > R); a positive obstacle (a pole, §C.2.4) shortens them (R2 < R).

Choice of α (§C.2.6). The thesis reads the reference ray R = 180 cm on the sidewalk and R + ΔR = 220 cm
beyond a 10 cm drop. With ΔR = Δz / sin α this gives sin α = 0.1 / 0.4, α = 14.48°, and h = R sin α =
0.45 m: a mount 45 cm above the ground, the reference ray landing 1.74 m ahead (1.80 m along the ray).
The defaults reproduce exactly those figures; for another mount height ``tilt_for_reference_range``
gives the α that keeps R = 1.8 m (α = asin(h / R)).

Sensor model: range noise N(0, σ) (SICK LMS 2xx statistical error, 1σ ≈ 5 mm), output quantised to
the resolution (1 mm in mm mode, max range 8 m; the cm mode reaches ~30-80 m at 1 cm), beams without a
return (or dropped, with probability ``dropout_prob``) read ``max_range_m``.

Invalid-beam fault (off by default): a real LMS 2xx reports dazzle and measurement errors as error
codes (>= 8183 in mm mode), which its driver turns into NaN, *unknown* (:class:`classic.types.LaserScan`).
``invalid_beam_prob`` makes single beams NaN independently; ``dazzle_prob`` is the per-scan chance of
a run of ``dazzle_beams`` consecutive NaN beams (the sun or a reflector in the scanner's eye),
centred at a beam drawn uniformly in ``dazzle_centre_deg``. The fault's draws come after the noise
and dropout draws of the same seeded stream, only when it is on: with it off the scans are unchanged.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from operator import itemgetter

import numpy as np
import pybullet as p

from classic.errors import ConfigError
from classic.perception.scanner import ScannerGeometry
from classic.types import LaserScan, Pose2D

log = logging.getLogger(__name__)

REFERENCE_RANGE_M = 1.80
"""§C.2.6: the reference ray R reads 180 cm on the sidewalk."""


def tilt_for_reference_range(height_m: float, reference_range_m: float = REFERENCE_RANGE_M) -> float:
    """The tilt α (rad) that makes the central ray of a mount ``height_m`` high read ``reference_range_m``."""
    if not 0.0 < height_m < reference_range_m:
        raise ConfigError(f"laser height {height_m} m must be in (0, {reference_range_m}) m")
    return math.asin(height_m / reference_range_m)


@dataclass(frozen=True)
class LaserConf:
    """The tilted laser: mount, tilt and SICK-like sensor characteristics (SI units)."""

    height_m: float = 0.45
    """Mount height above the ground the chair stands on (§C.2.6: h = R sin α = 1.8 m x 0.25)."""
    tilt_rad: float = math.asin(0.45 / REFERENCE_RANGE_M)
    """Downward pitch α of the scan plane: 14.48°, so R = 1.80 m and a 10 cm drop reads 2.20 m."""
    forward_m: float = 0.45
    """Mount position ahead of the chair's reference point (wheel axle centre), along body x."""
    fov_deg: float = 180.0
    resolution_deg: float = 1.0
    max_range_m: float = 8.0
    """SICK LMS 2xx mm mode: 8 m (cm mode: ~30-80 m)."""
    range_noise_std_m: float = 0.005
    range_resolution_m: float = 0.001
    """Output quantisation (mm mode); 0 disables it."""
    dropout_prob: float = 0.0
    """Per-beam probability of no return (reads max range)."""
    ray_start_m: float = 0.05
    """Rays start this far out from the mount, so they begin outside the chair's own links."""
    invalid_beam_prob: float = 0.0
    """Per-beam probability of an invalid reading (NaN: an error code), independently per beam."""
    dazzle_prob: float = 0.0
    """Per-scan probability of a dazzle: a run of NaN beams."""
    dazzle_beams: tuple[int, int] = (5, 30)
    """Length of a dazzle run in beams, drawn uniformly in [lo, hi]."""
    dazzle_centre_deg: tuple[float, float] = (60.0, 120.0)
    """Beam angle range (SICK convention, 90 = ahead) the run's centre is drawn in."""

    def __post_init__(self) -> None:
        if not 0.0 < self.tilt_rad < math.pi / 2:
            raise ValueError(f"tilt_rad {self.tilt_rad} must be in (0, pi/2)")
        if self.height_m <= 0.0 or self.max_range_m <= self.ray_start_m or self.ray_start_m < 0.0:
            raise ValueError("need height_m > 0 and max_range_m > ray_start_m >= 0")
        if self.resolution_deg <= 0.0 or not 0.0 < self.fov_deg <= 360.0:
            raise ValueError("need resolution_deg > 0 and fov_deg in (0, 360]")
        if self.range_noise_std_m < 0.0 or self.range_resolution_m < 0.0:
            raise ValueError("range noise and resolution must be >= 0")
        for name in ("dropout_prob", "invalid_beam_prob", "dazzle_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} {getattr(self, name)} must be in [0, 1]")
        lo, hi = self.dazzle_beams
        if not 1 <= lo <= hi:
            raise ValueError(f"dazzle_beams {self.dazzle_beams} must be 1 <= lo <= hi")
        if not self.dazzle_centre_deg[0] <= self.dazzle_centre_deg[1]:
            raise ValueError(f"dazzle_centre_deg {self.dazzle_centre_deg} must be (lo, hi) with lo <= hi")

    @property
    def num_beams(self) -> int:
        return round(self.fov_deg / self.resolution_deg) + 1

    def scanner_geometry(self, half_width_m: float = 0.35) -> ScannerGeometry:
        """The same mount as :class:`classic.perception.curbs.ScannerGeometry`, which curb detection reasons with.

        ``half_width_m`` is the chair's half-width (m), from which the MRDD/MRDG margins are measured.
        """
        return ScannerGeometry(
            height_m=self.height_m,
            tilt_rad=self.tilt_rad,
            forward_m=self.forward_m,
            first_angle_rad=math.radians(90.0 - self.fov_deg / 2.0),
            resolution_rad=math.radians(self.resolution_deg),
            num_beams=self.num_beams,
            max_range_m=self.max_range_m,
            half_width_m=half_width_m,
        )


def beam_angles(conf: LaserConf) -> np.ndarray:
    """SICK beam angles (rad): 0 = right, pi/2 = ahead, pi = left (for a 180° field of view)."""
    start = math.radians(90.0 - conf.fov_deg / 2.0)
    return start + np.radians(conf.resolution_deg) * np.arange(conf.num_beams)


def beam_directions_body(conf: LaserConf, angles_rad: np.ndarray) -> np.ndarray:
    """Unit direction of each beam in the chair's body frame (x forward, y left, z up), shape (N, 3)."""
    beta = np.asarray(angles_rad, dtype=float) - math.pi / 2.0
    ca, sa = math.cos(conf.tilt_rad), math.sin(conf.tilt_rad)
    return np.stack([np.cos(beta) * ca, np.sin(beta), -np.cos(beta) * sa], axis=-1)


def expected_range_flat(conf: LaserConf, angles_rad: np.ndarray, drop_m: float = 0.0) -> np.ndarray:
    """Noise-free range (m) of each beam on a flat plane ``height_m + drop_m`` below the mount.

    r = (h + Δz) / (sin α sin φ); beams that never reach the plane within range read ``max_range_m``.
    ``drop_m`` > 0 is a plane below the chair's ground (a curb drop), < 0 a raised one.
    """
    depth = conf.height_m + drop_m
    down = np.sin(np.asarray(angles_rad, dtype=float)) * math.sin(conf.tilt_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(down > 1e-12, depth / down, np.inf)
    if depth <= 0.0:
        r = np.full_like(r, np.inf)
    return np.where(r <= conf.max_range_m, r, conf.max_range_m)


def ground_line_distance_m(conf: LaserConf, drop_m: float = 0.0) -> float:
    """Horizontal distance (m) ahead of the mount where all beams meet a flat plane Δz lower."""
    return (conf.height_m + drop_m) / math.tan(conf.tilt_rad)


def mount_position(conf: LaserConf, pose: Pose2D, ground_z_m: float = 0.0) -> tuple[float, float, float]:
    """World position of the mount for a chair at ``pose`` standing on ground at ``ground_z_m``."""
    return (
        pose.x_m + conf.forward_m * math.cos(pose.theta_rad),
        pose.y_m + conf.forward_m * math.sin(pose.theta_rad),
        ground_z_m + conf.height_m,
    )


class TiltedLaser:
    """Casts the tilted scan in a pybullet client: one ``rayTestBatch`` per scan, its results read in bulk
    (no per-beam Python loop), plus a re-cast of only the beams that hit ``ignore_body`` (normally none,
    since rays start ``ray_start_m`` out of the mount)."""

    MAX_RECASTS = 4
    RECAST_STEP_M = 0.01

    def __init__(self, client_id: int, conf: LaserConf | None = None, rng: np.random.Generator | None = None):
        self.client_id = client_id
        self.conf = conf or LaserConf()
        if rng is None:
            raise ConfigError("TiltedLaser needs a numpy Generator (seeded noise); got None")
        self.rng = rng
        self.angles_rad = beam_angles(self.conf)
        self.angles_rad.flags.writeable = False  # shared by every scan's LaserScan (read-only)
        self._dirs_body = beam_directions_body(self.conf, self.angles_rad)
        self._n = n = len(self._dirs_body)
        # both ends of every ray in the body frame, homogeneous: (2N, 4) @ [yaw rotation; origin] = world
        d = self._dirs_body
        ends = np.concatenate([d * self.conf.ray_start_m, d * self.conf.max_range_m])
        self._ends_h = np.concatenate([ends, np.ones((2 * n, 1))], axis=1)
        # clipping to max before quantising changes nothing when the maximum quantises to >= itself
        # (values past it then quantise to >= max and are cut back to max after): skip that clip
        self._clip_top = (
            not self.conf.range_resolution_m > 0.0
            or self._quantise(np.array([self.conf.max_range_m]))[0] < self.conf.max_range_m
        )
        self.recast_count = 0
        """How many beams had to be re-cast past ``ignore_body`` (diagnostic)."""

    def world_directions(self, yaw_rad: float) -> np.ndarray:
        """Beam unit directions in the world for a chair heading ``yaw_rad`` (flat chair), shape (N, 3)."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        return self._dirs_body @ np.array(((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0)))  # yaw rotation

    def _cast(self, origin: np.ndarray, dirs: np.ndarray, start) -> tuple[np.ndarray, np.ndarray]:
        """One rayTestBatch from ``start`` (m, scalar or per ray) to ``max_range_m``: (body ids, ranges m)."""
        conf, n = self.conf, len(dirs)
        frm = origin + dirs * (start if np.ndim(start) == 0 else start[:, None])
        hits = p.rayTestBatch(frm, origin + dirs * conf.max_range_m, numThreads=1, physicsClientId=self.client_id)
        body = np.fromiter(map(_BODY, hits), np.int64, n)
        frac = np.fromiter(map(_FRACTION, hits), np.float64, n)
        return body, start + frac * (conf.max_range_m - start)

    def true_ranges(self, mount_position_xyz, yaw_rad: float, ignore_body: int | None = None) -> np.ndarray:
        """Noise-free range (m) from the mount to the first hit along each beam; ``max_range_m`` if none.

        Beams that hit ``ignore_body`` (the chair itself) are re-cast from a centimetre past the hit:
        Bullet still reports a surface a ray starts within ~1 mm of.
        """
        conf, n = self.conf, self._n
        ox, oy, oz = np.asarray(mount_position_xyz, dtype=float).reshape(3).tolist()
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        ends = self._ends_h @ np.array(((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0), (ox, oy, oz)))
        hits = p.rayTestBatch(ends[:n], ends[n:], numThreads=1, physicsClientId=self.client_id)
        # a miss reads fraction 1: its range start + 1 x span is the maximum, up to rounding
        r = np.fromiter(map(_FRACTION, hits), np.float64, n)
        r *= conf.max_range_m - conf.ray_start_m
        r += conf.ray_start_m  # = start + fraction x span
        if ignore_body is None or ignore_body not in map(_BODY, hits):
            return np.minimum(r, conf.max_range_m, out=r)
        body = np.fromiter(map(_BODY, hits), np.int64, n)
        self_hit = body == ignore_body
        origin, dirs = np.array(((ox, oy, oz),)), self.world_directions(yaw_rad)
        ranges = np.where((body >= 0) & ~self_hit, r, conf.max_range_m)
        todo = np.flatnonzero(self_hit)
        start = r[self_hit] + self.RECAST_STEP_M
        for attempt in range(self.MAX_RECASTS):
            self.recast_count += len(todo)
            log.debug("laser: %d beams hit the chair's own body, re-cast", len(todo))
            body, r = self._cast(origin, dirs[todo], start)
            self_hit = body == ignore_body
            ok = (body >= 0) & ~self_hit
            ranges[todo[ok]] = r[ok]
            if not self_hit.any() or attempt == self.MAX_RECASTS - 1:
                break
            todo, start = todo[self_hit], r[self_hit] + self.RECAST_STEP_M
        return ranges

    def _quantise(self, meas: np.ndarray) -> np.ndarray:
        """Round ``meas`` (m) in place to the output resolution, at most ``max_range_m``."""
        res = self.conf.range_resolution_m
        np.divide(meas, res, out=meas)
        np.rint(meas, out=meas)  # = np.round: half to even
        np.multiply(meas, res, out=meas)
        return np.minimum(meas, self.conf.max_range_m, out=meas)  # rounding can step past the maximum

    def scan(self, t_s: float, mount_position_xyz, yaw_rad: float, ignore_body: int | None = None) -> LaserScan:
        """One sweep from the mount at ``mount_position_xyz`` (world m) for a chair heading ``yaw_rad``."""
        conf = self.conf
        r = self.true_ranges(mount_position_xyz, yaw_rad, ignore_body)
        n = self._n
        # the same draws in the same order whatever the settings (noise, then dropout): seeded streams
        std = conf.range_noise_std_m
        if std:
            meas = self.rng.normal(0.0, std, size=n)
            meas += r
        else:
            meas = r.copy()
        u = self.rng.random(n)  # drawn even without dropout, so the noise stream is the same
        np.maximum(meas, 0.0, out=meas)  # clip to [0, max] (ufuncs: no np.clip wrapper per scan)
        if self._clip_top:
            np.minimum(meas, conf.max_range_m, out=meas)
        if conf.range_resolution_m > 0.0:
            self._quantise(meas)
        lost = r >= conf.max_range_m  # no return
        if conf.dropout_prob > 0.0:
            lost |= u < conf.dropout_prob
        np.putmask(meas, lost, conf.max_range_m)
        if conf.invalid_beam_prob > 0.0 or conf.dazzle_prob > 0.0:
            self._invalidate(meas)
        return LaserScan(t_s=t_s, angles_rad=self.angles_rad, ranges_m=meas, max_range_m=conf.max_range_m)

    def _invalidate(self, meas: np.ndarray) -> None:
        """The invalid-beam fault (module doc): NaN in place, from the seeded stream."""
        conf, n = self.conf, self._n
        if conf.invalid_beam_prob > 0.0:
            meas[self.rng.random(n) < conf.invalid_beam_prob] = np.nan
        if conf.dazzle_prob > 0.0 and self.rng.random() < conf.dazzle_prob:
            length = int(self.rng.integers(conf.dazzle_beams[0], conf.dazzle_beams[1] + 1))
            centre = math.radians(float(self.rng.uniform(*conf.dazzle_centre_deg)))
            k = int(np.argmin(np.abs(self.angles_rad - centre)))
            meas[max(0, k - length // 2) : min(n, k - length // 2 + length)] = np.nan


_BODY = itemgetter(0)
_FRACTION = itemgetter(2)
