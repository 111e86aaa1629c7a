"""Simulated Garmin GPS 18 5Hz: a receiver error model and its NMEA output (§2.8-2.11, §3.7.3-3.7.4).

The horizontal error of one epoch is the sum of (per ENU axis, metres)

* ``bias``: first-order Gauss-Markov, time constant ``bias_tau_s`` (tens of minutes to hours), the
  atmospheric / satellite-geometry drift of §2.11 ("deviation" of 0 to 10 m over hours);
* ``wander``: a second, faster Gauss-Markov (minutes): the "random but time-correlated" error of
  Fig 2.10; together with ``noise_sigma_m`` it sets the ~5 cm step between readings of a parked
  receiver (§2.10, Fig 2.8);
* ``jump``: a Poisson process of jump events (multipath, satellites entering and leaving, §2.11): the
  error leaps ``jump_min_m``-``jump_max_m`` (log-uniform, random direction) and sits there
  ``jump_min_s``-``jump_max_s`` (log-uniform), then returns; jumps do not overlap;
* ``noise``: white noise, std ``noise_sigma_m`` per axis.

Shadowing (trees, buildings): each sample carries ``shadow`` in [0, 1] decided by the world; it
multiplies the white noise and the wander by ``1 + shadow_*_gain * shadow``, the jump rate by
``1 + shadow_jump_gain * shadow`` and adds ``dropout_shadow_rate_hz * shadow`` to the rate of dropouts
(no fix for ``dropout_min_s``-``dropout_max_s``). HDOP and the PGRME estimates follow the shadow and
the configured noise level, not the actual error: like a real receiver's, they track it only loosely.

Epochs lie on a fixed ``rate_hz`` grid ``t_k = k / rate_hz`` of the caller's clock. The model consumes
a fixed number of random numbers per epoch and steps through every epoch up to the one due, so the
error at epoch ``k`` depends only on the seed and ``k`` (and the shadow given), whatever rate the
caller samples at.

The configuration and the named presets (with their measured figures) are in
:mod:`wheelenv.sensors.gps_presets`; the demo log and the calibration CLI (``python -m
wheelenv.sensors.gps --write-demo-log PATH | --calibrate``) in :mod:`wheelenv.sensors.gps_tools`.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from classic.gps.nmea import format_lat, format_lon, nmea_sentence
from classic.types import GpsFix
from wheelenv.sensors.errors import SensorError
from wheelenv.sensors.gps_presets import PRESET_FIGURES, GpsErrorConf, gps_preset

__all__ = [
    "KNOT_M_S",
    "PRESET_FIGURES",
    "GpsErrorConf",
    "GpsErrorParts",
    "GpsErrorSeries",
    "GpsSimulator",
    "SensorError",
    "gps_preset",
    "nmea_epoch",
]

KNOT_M_S = 1852.0 / 3600.0
_N_NORMAL = 11  # standard normals consumed per epoch (fixed, for rate-independent reproducibility)
_N_UNIFORM = 6  # uniforms consumed per epoch
_BLOCK = 2048  # epochs drawn per block
_PRNS = (2, 4, 5, 9, 12, 15, 17, 21, 24, 26, 29, 31)


@dataclass(frozen=True)
class GpsErrorParts:
    """The error components of one epoch, ENU metres (ex, ey) each; ``fix`` False in a dropout."""

    bias: tuple[float, float]
    wander: tuple[float, float]
    jump: tuple[float, float]
    noise: tuple[float, float]
    fix: bool
    jumping: bool

    @property
    def total(self) -> tuple[float, float]:
        return (
            self.bias[0] + self.wander[0] + self.jump[0] + self.noise[0],
            self.bias[1] + self.wander[1] + self.jump[1] + self.noise[1],
        )


@dataclass(frozen=True)
class GpsErrorSeries:
    """Error components of consecutive epochs, arrays (n, 2) in ENU metres; ``fix`` (n,) bool."""

    t_s: np.ndarray
    bias: np.ndarray
    wander: np.ndarray
    jump: np.ndarray
    noise: np.ndarray
    fix: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.bias + self.wander + self.jump + self.noise


def _log_uniform(u: float, lo: float, hi: float) -> float:
    return lo * (hi / lo) ** u if hi > lo else lo


class GpsSimulator:
    """One simulated receiver: ``sample()`` at any rate, ``nmea()`` for its NMEA 0183 output.

    ``sample(t_s, x_m, y_m, shadow)`` returns ``None`` unless a new ``rate_hz`` epoch is due at
    ``t_s``; then a :class:`GpsFix` for the latest due epoch (earlier skipped epochs still advance the
    error state). In a dropout the receiver keeps talking: the fix has ``lat_deg = lon_deg = None``
    and ``quality = 0`` (``has_fix`` False), as a real receiver's empty sentences decode.

    Random numbers are drawn in blocks of ``_BLOCK`` epochs (numpy); an epoch reached one at a time
    (the usual caller) is then computed with Python floats on the block's rows (:meth:`_step`), several
    at once with arrays (:meth:`_run`). Both consume the same rows with the same scalar arithmetic, so
    the two paths give the same numbers bit for bit.
    """

    def __init__(self, conf: GpsErrorConf, frame, rng: np.random.Generator):
        self.conf = conf
        self.frame = frame
        self._rng = rng
        c = conf
        dt = 1.0 / c.rate_hz
        self._dt = dt
        a_b, a_w = math.exp(-dt / c.bias_tau_s), math.exp(-dt / c.wander_tau_s)
        self._gm_a = np.array([a_b, a_b, a_b, a_w, a_w])
        sig = np.array([c.bias_sigma_m] * 3 + [c.wander_sigma_m] * 2)
        self._gm_s = sig * np.sqrt(1.0 - self._gm_a**2)
        self._gm = sig * rng.standard_normal(5)  # stationary state before epoch 0: bias x, y, z, wander x, y
        # buffered rows (Gauss-Markov states, normals, uniforms); rows before _pos are used
        self._buf: tuple[np.ndarray, ...] = (np.empty((0, 5)), np.empty((0, _N_NORMAL)), np.empty((0, _N_UNIFORM)))
        self._pos = 0
        # _buf[k][_rows_at:] as flat lists of floats for _step (flat: 3 lists per block, not one per row,
        # so the cyclic garbage collector has nothing new to track)
        self._rows: tuple[list[float], list[float], list[float]] | None = None
        self._rows_at = 0
        self._k = -1  # last epoch advanced
        self._jump_until = 0  # the current jump covers epochs < _jump_until
        self._jump = (0.0, 0.0)
        self._drop_until = -1  # no fix for epochs < _drop_until; next dropout from _drop_until + 1
        self._last_row: tuple[float, ...] = ()
        self._last_true: tuple[float, float, float] | None = None  # (t_s, x, y) of the last fix
        self._last_t_s = -math.inf
        self._day: float | None = None  # day index of the cached UTC date string _date
        self._date = c.date
        self._bw2 = c.bias_sigma_m**2 + c.wander_sigma_m**2
        self._bw = max(math.hypot(c.bias_sigma_m, c.wander_sigma_m), 1e-9)
        self._pe_dec = 1 if c.uere_m >= 0.5 else 3  # decimals of HPE / VPE / EPE
        self.last_error_m: tuple[float, float] | None = None
        """True ENU error (ex, ey) in m of the last returned fix; None after a no-fix epoch."""
        self.last_parts: GpsErrorParts | None = None
        """Error components of the last returned epoch (for tests and benchmarks)."""

    # ---- the error process ------------------------------------------------------------------------
    def _fill(self, n: int) -> None:
        """Make at least ``n`` unused epochs buffered, drawing whole blocks from the generator."""
        have = len(self._buf[1]) - self._pos
        if have >= n:
            return
        parts = [[b[self._pos :]] for b in self._buf]
        for _ in range(-(-(n - have) // _BLOCK)):
            normals = self._rng.standard_normal((_BLOCK, _N_NORMAL))
            uniforms = self._rng.random((_BLOCK, _N_UNIFORM))
            # x_k = a x_{k-1} + s n_k per state, continued from the last state (Gauss-Markov recursion)
            gm = np.empty((_BLOCK, 5))
            for j in range(5):
                gm[:, j] = lfilter(
                    [self._gm_s[j]], [1.0, -self._gm_a[j]], normals[:, j], zi=[self._gm_a[j] * self._gm[j]]
                )[0]
            self._gm = gm[-1].copy()
            for lst, new in zip(parts, (gm, normals, uniforms), strict=True):
                lst.append(new)
        self._buf = tuple(np.concatenate(lst) for lst in parts)
        self._pos = 0
        self._rows = None

    def _take(self, n: int) -> list[np.ndarray]:
        """The next ``n`` epochs of (Gauss-Markov states, normals, uniforms), drawing blocks as needed."""
        self._fill(n)
        i = self._pos
        self._pos = i + n
        return [b[i : i + n] for b in self._buf]

    def _start_jump(self, k: int, u: list[float]) -> int:
        """A jump starts at epoch ``k`` from the epoch's uniforms ``u`` (Python floats); its length."""
        c = self.conf
        amp = _log_uniform(u[1], c.jump_min_m, c.jump_max_m)
        ang = 2.0 * math.pi * u[2]
        self._jump = (amp * math.cos(ang), amp * math.sin(ang))
        length = max(1, round(_log_uniform(u[3], c.jump_min_s, c.jump_max_s) / self._dt))
        self._jump_until = k + length
        return length

    def _start_dropout(self, k: int, u: list[float]) -> int:
        """A dropout starts at epoch ``k`` from the epoch's uniforms ``u``; its length in epochs."""
        c = self.conf
        length = max(1, round(_log_uniform(u[5], c.dropout_min_s, c.dropout_max_s) / self._dt))
        self._drop_until = k + length
        return length

    def _run(self, n: int, shadow: float) -> GpsErrorSeries:
        """Advance ``n`` epochs at a constant ``shadow`` and return their error components (arrays)."""
        c, dt = self.conf, self._dt
        gm, normals, u = self._take(n)
        k0 = self._k + 1
        ks = k0 + np.arange(n)
        # jumps (uniforms 0-3): Poisson starts while no jump is active, log-uniform size and duration
        jump = np.zeros((n, 2))
        if self._jump_until > k0:
            jump[: self._jump_until - k0] = self._jump
        p_jump = c.jump_rate_hz * (1.0 + c.shadow_jump_gain * shadow) * dt
        for i in np.flatnonzero(u[:, 0] < p_jump).tolist():
            if k0 + i < self._jump_until:
                continue
            length = self._start_jump(k0 + i, u[i].tolist())
            jump[i : i + length] = self._jump
        # dropouts (uniforms 4-5): at least one fix between two of them
        fix = ks >= self._drop_until
        p_drop = (c.dropout_rate_hz + c.dropout_shadow_rate_hz * shadow) * dt
        for i in np.flatnonzero(u[:, 4] < p_drop).tolist():
            if k0 + i <= self._drop_until:
                continue
            length = self._start_dropout(k0 + i, u[i].tolist())
            fix[i : i + length] = False
        self._k = k0 + n - 1
        sig = c.noise_sigma_m * (1.0 + c.shadow_noise_gain * shadow)
        self._last_row = (*gm[-1].tolist(), *normals[-1].tolist())
        wander = (1.0 + c.shadow_wander_gain * shadow) * gm[:, 3:5]
        return GpsErrorSeries(
            t_s=ks * dt, bias=gm[:, 0:2], wander=wander, jump=jump, noise=sig * normals[:, 5:7], fix=fix
        )

    def _step(self, shadow: float, dropout: bool) -> GpsErrorParts:
        """Advance one epoch: :meth:`_run` for ``n = 1`` with Python floats (same rows, same arithmetic)."""
        self._fill(1)
        if self._rows is None:
            self._rows_at = self._pos
            self._rows = tuple(b[self._pos :].ravel().tolist() for b in self._buf)
        i = self._pos - self._rows_at
        self._pos += 1
        rg, rn, ru = self._rows
        g, nr = rg[5 * i : 5 * i + 5], rn[_N_NORMAL * i : _N_NORMAL * (i + 1)]
        u = ru[_N_UNIFORM * i : _N_UNIFORM * (i + 1)]
        c, dt = self.conf, self._dt
        k = self._k = self._k + 1
        if u[0] < c.jump_rate_hz * (1.0 + c.shadow_jump_gain * shadow) * dt and k >= self._jump_until:
            self._start_jump(k, u)
        fix = k >= self._drop_until
        if u[4] < (c.dropout_rate_hz + c.dropout_shadow_rate_hz * shadow) * dt and k > self._drop_until:
            self._start_dropout(k, u)
            fix = False
        sig = c.noise_sigma_m * (1.0 + c.shadow_noise_gain * shadow)
        self._last_row = (*g, *nr)
        wf = 1.0 + c.shadow_wander_gain * shadow
        jumping = self._jump_until > k
        return GpsErrorParts(
            bias=(g[0], g[1]),
            wander=(wf * g[3], wf * g[4]),
            jump=self._jump if jumping else (0.0, 0.0),
            noise=(sig * nr[5], sig * nr[6]),
            fix=fix and not dropout,
            jumping=jumping,
        )

    def error_series(self, n_epochs: int, shadow: float = 0.0) -> GpsErrorSeries:
        """Advance ``n_epochs`` epochs at a constant ``shadow`` and return their error components.

        The same process as :meth:`sample` without the geodesy (fast): for calibration and tests.
        """
        _check_shadow(shadow)
        return self._run(int(n_epochs), shadow)

    # ---- fixes --------------------------------------------------------------------------------------
    def sample(self, t_s: float, x_m: float, y_m: float, shadow: float = 0.0, dropout: bool = False) -> GpsFix | None:
        """The fix of the epoch due at ``t_s`` (s) for the true ENU position (m), else ``None``.

        ``shadow`` in [0, 1] degrades reception; ``dropout=True`` forces no fix (e.g. under a roof).
        Skipped epochs advance at this ``shadow``. ``fix.t_s`` is ``t_s`` (receive time); ``utc_s`` is the
        epoch's. lat/lon are exact (truth + error); :meth:`nmea` rounds them to ``minute_decimals``.
        """
        if not 0.0 <= shadow <= 1.0:
            _check_shadow(shadow)
        if not (math.isfinite(t_s) and math.isfinite(x_m) and math.isfinite(y_m)):
            raise SensorError("GpsSimulator.sample: non-finite time or position")
        k = math.floor(t_s * self.conf.rate_hz + 1e-9)
        if t_s < self._last_t_s:
            raise SensorError(f"GpsSimulator.sample: time went backwards ({t_s} < {self._last_t_s} s)")
        self._last_t_s = t_s
        if k <= self._k:
            return None
        if k == self._k + 1:
            parts = self._step(shadow, dropout)
        else:
            r = self._run(k - self._k, shadow)
            parts = GpsErrorParts(
                bias=tuple(r.bias[-1].tolist()),
                wander=tuple(r.wander[-1].tolist()),
                jump=tuple(r.jump[-1].tolist()),
                noise=tuple(r.noise[-1].tolist()),
                fix=bool(r.fix[-1]) and not dropout,
                jumping=self._jump_until > k,
            )
        self.last_parts = parts
        return self._make_fix(t_s, k, x_m, y_m, shadow, parts)

    def _date_of(self, day: float) -> str:
        """ISO UTC date ``day`` days after ``conf.date`` (formatted once per day)."""
        if day != self._day:
            self._date = (_dt.date.fromisoformat(self.conf.date) + _dt.timedelta(days=int(day))).isoformat()
            self._day = day
        return self._date

    def _make_fix(self, t_s: float, k: int, x_m: float, y_m: float, shadow: float, parts: GpsErrorParts) -> GpsFix:
        c = self.conf
        utc = c.utc_start_s + k * self._dt
        day, utc_s = divmod(utc, 86400.0)
        date = self._date_of(day)
        utc_s = round(utc_s, 2)
        if not parts.fix:
            self.last_error_m = None
            self._last_true = None
            return GpsFix(t_s=t_s, utc_s=utc_s, date=date, quality=0, fix_mode=1, num_sats=0)
        row = self._last_row  # this epoch's Gauss-Markov states (0-4), then its normals (5-15)
        sig = c.noise_sigma_m * (1.0 + c.shadow_noise_gain * shadow)
        ez = row[2] * c.vdop_ratio + sig * c.vdop_ratio * row[12]
        sats = max(4, min(12, round(c.num_sats - 3.0 * shadow) - (1 if parts.jumping else 0)))
        hdop = c.hdop * (1.0 + c.hdop_shadow_gain * shadow) * math.exp(c.hdop_jitter * row[13])
        hdop *= math.sqrt(c.num_sats / sats)
        hdop = max(0.5, round(hdop, 1))
        vdop = round(hdop * c.vdop_ratio, 1)
        pdop = round(math.hypot(hdop, vdop), 1)
        level = math.sqrt(self._bw2 + sig**2) / self._bw
        dec = self._pe_dec
        hpe = round(c.uere_m * hdop * level, dec)
        vpe = round(hpe * c.vdop_ratio, dec)
        epe = round(math.hypot(hpe, vpe), dec)
        b, w, j, n = parts.bias, parts.wander, parts.jump, parts.noise
        ex, ey = b[0] + w[0] + j[0] + n[0], b[1] + w[1] + j[1] + n[1]  # GpsErrorParts.total
        lat, lon = self.frame.to_geodetic(x_m + ex, y_m + ey)
        speed, course = None, None
        last = self._last_true
        if last is not None and t_s > last[0]:
            t0, x0, y0 = last
            vx = (x_m - x0) / (t_s - t0) + c.speed_sigma_m_s * row[14]
            vy = (y_m - y0) / (t_s - t0) + c.speed_sigma_m_s * row[15]
            speed = round(math.hypot(vx, vy) / KNOT_M_S, 2) * KNOT_M_S
            course = round(math.degrees(math.atan2(vx, vy)) % 360.0, 1) % 360.0
        self._last_true = (t_s, x_m, y_m)
        self.last_error_m = (ex, ey)
        return GpsFix(
            t_s=t_s,
            utc_s=utc_s,
            date=date,
            lat_deg=float(lat),
            lon_deg=float(lon),
            alt_m=round(c.alt_m + float(ez), 1),
            geoid_sep_m=c.geoid_sep_m,
            quality=c.fix_quality,
            fix_mode=3,
            num_sats=sats,
            hdop=hdop,
            pdop=pdop,
            vdop=vdop,
            speed_m_s=speed,
            course_deg=course,
            hpe_m=hpe,
            vpe_m=vpe,
            epe_m=epe,
        )

    def nmea(self, fix: GpsFix) -> bytes:
        """The epoch as NMEA 0183 sentences GGA, RMC, VTG, GSA, PGRME (checksummed, CRLF)."""
        return nmea_epoch(fix, self.conf.minute_decimals)


def _check_shadow(shadow: float) -> None:
    if not 0.0 <= shadow <= 1.0:
        raise SensorError(f"shadow must be in [0, 1], got {shadow!r}")


# ---- NMEA output ------------------------------------------------------------------------------------
def _fmt_opt(value: float | None, fmt: str) -> str:
    return "" if value is None else format(value, fmt)


def nmea_epoch(fix: GpsFix, minute_decimals: int = 5) -> bytes:
    """Encode one :class:`GpsFix` as GGA, RMC, VTG, GSA and PGRME sentences (ASCII bytes)."""
    utc = fix.utc_s if fix.utc_s is not None else 0.0
    cs = round(utc * 100.0)
    hh, rem = divmod(cs, 360000)
    mm, rem = divmod(rem, 6000)
    ss = rem / 100.0
    hms = f"{hh % 24:02d}{mm:02d}{ss:05.2f}"
    date = _dt.date.fromisoformat(fix.date) if fix.date else _dt.date(2010, 6, 15)
    dmy = date.strftime("%d%m%y")
    if fix.has_fix:
        lat, ns = format_lat(fix.lat_deg, minute_decimals)
        lon, ew = format_lon(fix.lon_deg, minute_decimals)
    else:
        lat = ns = lon = ew = ""
    quality = fix.quality if fix.has_fix else 0
    sats = fix.num_sats or 0
    mode = {0: "N", 1: "A", 2: "D", 4: "R", 5: "F"}.get(quality, "A")
    speed_kn = None if fix.speed_m_s is None else fix.speed_m_s / KNOT_M_S
    lines = [
        f"GPGGA,{hms},{lat},{ns},{lon},{ew},{quality},{sats:02d},{_fmt_opt(fix.hdop, '.1f')},"
        f"{_fmt_opt(fix.alt_m, '.1f')},M,{_fmt_opt(fix.geoid_sep_m, '.1f')},M,,",
        f"GPRMC,{hms},{'A' if fix.has_fix else 'V'},{lat},{ns},{lon},{ew},{_fmt_opt(speed_kn, '.2f')},"
        f"{_fmt_opt(fix.course_deg, '.1f')},{dmy},,,{mode}",
        f"GPVTG,{_fmt_opt(fix.course_deg, '.1f')},T,,M,{_fmt_opt(speed_kn, '.2f')},N,"
        f"{_fmt_opt(None if speed_kn is None else fix.speed_m_s * 3.6, '.2f')},K,{mode}",
        "GPGSA,A,{},{},{},{},{}".format(
            fix.fix_mode or 1,
            ",".join([f"{p:02d}" for p in _PRNS[:sats]] + [""] * (12 - sats)),
            _fmt_opt(fix.pdop, ".1f"),
            _fmt_opt(fix.hdop, ".1f"),
            _fmt_opt(fix.vdop, ".1f"),
        ),
    ]
    if fix.has_fix and fix.hpe_m is not None:
        pe = ".1f" if (fix.hpe_m >= 0.5 or fix.hpe_m == round(fix.hpe_m, 1)) else ".3f"
        lines.append(f"PGRME,{_fmt_opt(fix.hpe_m, pe)},M,{_fmt_opt(fix.vpe_m, pe)},M,{_fmt_opt(fix.epe_m, pe)},M")
    return "".join(nmea_sentence(body) for body in lines).encode("ascii")


if __name__ == "__main__":
    from wheelenv.sensors.gps_tools import main as _main

    raise SystemExit(_main())
