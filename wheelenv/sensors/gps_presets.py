"""GPS receiver error presets: :class:`GpsErrorConf` and the named presets (§2.9-2.11, §3.7.4).

Measured preset figures (horizontal error, ``.venv/bin/python -m wheelenv.sensors.gps --calibrate``,
8 receivers x 24 h at 5 Hz, shadow 0; also in :data:`PRESET_FIGURES`):

=============  ========  =========  =========  =====================================
preset         RMS       p95        jumps/h    notes
=============  ========  =========  =========  =====================================
gps18-waas     2.45 m    4.35 m     4.0        §2.9-2.10: 2-3 m RMS, 95 % < 5 m; 4.9 cm parked step
gps18-nowaas   9.96 m    18.0 m     6.2        "up to 10 m" (§2.9), spec 15 m (§2.10)
urban          5.51 m    10.2 m     35         jumps up to 30 m (§2.11), 0.7 % no-fix epochs
rtk            0.021 m   0.036 m    0          the occasional precise device (§3.7.4)
=============  ========  =========  =========  =====================================
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from dataclasses import dataclass

from classic.config import from_mapping
from classic.errors import ConfigError


@dataclass(frozen=True)
class GpsErrorConf:
    """GPS receiver error model. Lengths in m, times in s, rates in events per second (Hz)."""

    rate_hz: float = 5.0
    """Output rate of the GPS 18 5Hz (§2.7)."""
    bias_sigma_m: float = 1.62
    """Stationary std of the slow bias, per axis."""
    bias_tau_s: float = 3600.0
    wander_sigma_m: float = 0.35
    """Stationary std of the faster correlated error, per axis.

    Sized from the thesis' field evidence rather than only from the total RMS: the error is "roughly
    fixed over a period" so the initial bias subtraction holds for up to 30 min (§2.18.2, §3.8.4), and
    its filter returned to the start within 0.5-0.6 m (§3.8.3-3.8.4). With 0.35 m over 15 min the
    error drifts ~0.2 m per axis during a 3-minute test; 0.7 m over 10 min (drift ~0.5 m) contradicted
    that evidence.
    """
    wander_tau_s: float = 900.0
    noise_sigma_m: float = 0.022
    """White noise per axis; with the Gauss-Markov increments it gives ~5 cm between parked readings."""
    jump_rate_hz: float = 1.0 / 900.0
    jump_min_m: float = 3.0
    jump_max_m: float = 12.0
    jump_min_s: float = 2.0
    jump_max_s: float = 30.0
    dropout_rate_hz: float = 0.0
    """Rate of spontaneous no-fix intervals at shadow 0."""
    dropout_shadow_rate_hz: float = 1.0 / 120.0
    """Extra dropout rate at shadow 1."""
    dropout_min_s: float = 1.0
    dropout_max_s: float = 10.0
    shadow_noise_gain: float = 10.0
    shadow_wander_gain: float = 1.0
    shadow_jump_gain: float = 10.0
    hdop: float = 0.9
    """HDOP in open sky."""
    hdop_shadow_gain: float = 1.5
    hdop_jitter: float = 0.05
    """Log-normal jitter of the reported HDOP per epoch."""
    num_sats: int = 10
    uere_m: float = 2.0
    """Receiver's user-equivalent range error: HPE = uere_m * HDOP * noise level factor (PGRME)."""
    vdop_ratio: float = 1.6
    """VDOP / HDOP, and vertical / horizontal error."""
    fix_quality: int = 2
    """GGA quality reported with a fix: 1 GPS, 2 DGPS/WAAS, 4 RTK fixed."""
    speed_sigma_m_s: float = 0.05
    alt_m: float = 40.0
    """True altitude above mean sea level of the (flat) world."""
    geoid_sep_m: float = -32.0
    """Geoid separation reported in GGA (Montréal ~ -32 m)."""
    utc_start_s: float = 14.0 * 3600.0
    """UTC seconds of day at t_s = 0."""
    date: str = "2010-06-15"
    """UTC date at t_s = 0 (ISO)."""
    minute_decimals: int = 5
    """Decimals of the minutes in NMEA lat/lon (5: 1.9 cm in latitude)."""

    def __post_init__(self) -> None:
        positive = (
            "rate_hz",
            "bias_tau_s",
            "wander_tau_s",
            "jump_min_m",
            "jump_min_s",
            "dropout_min_s",
            "hdop",
            "uere_m",
            "vdop_ratio",
        )
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"GpsErrorConf.{name} must be > 0, got {getattr(self, name)!r}")
        for name, value in dataclasses.asdict(self).items():
            if not isinstance(value, float) or name == "geoid_sep_m":
                continue
            if not math.isfinite(value) or value < 0.0:
                raise ConfigError(f"GpsErrorConf.{name} must be finite and >= 0, got {value!r}")
        if self.jump_max_m < self.jump_min_m or self.jump_max_s < self.jump_min_s:
            raise ConfigError("GpsErrorConf: jump_max_* must be >= jump_min_*")
        if self.dropout_max_s < self.dropout_min_s:
            raise ConfigError("GpsErrorConf: dropout_max_s must be >= dropout_min_s")
        if not 4 <= self.num_sats <= 12:
            raise ConfigError(f"GpsErrorConf.num_sats must be in [4, 12], got {self.num_sats}")
        if self.fix_quality not in (1, 2, 4, 5):
            raise ConfigError(f"GpsErrorConf.fix_quality must be 1, 2, 4 or 5, got {self.fix_quality}")
        if not 1 <= self.minute_decimals <= 8:
            raise ConfigError("GpsErrorConf.minute_decimals must be in [1, 8]")
        try:
            _dt.date.fromisoformat(self.date)
        except ValueError as exc:
            raise ConfigError(f"GpsErrorConf.date: {exc}") from exc

    @classmethod
    def from_mapping(cls, data) -> GpsErrorConf:
        return from_mapping(cls, data)


_PRESETS: dict[str, dict] = {
    # Garmin GPS 18 5Hz with WAAS in a residential street (§2.9-2.10: "3 m", measured larger).
    "gps18-waas": {},
    # No correction signal: specification "15 m", thesis "up to 10 m" (§2.9-2.10).
    "gps18-nowaas": {
        "bias_sigma_m": 6.5,
        "bias_tau_s": 3600.0,
        "wander_sigma_m": 2.5,
        "wander_tau_s": 600.0,
        "noise_sigma_m": 0.02,
        "jump_rate_hz": 1.0 / 600.0,
        "jump_min_m": 5.0,
        "jump_max_m": 30.0,
        "hdop": 1.1,
        "uere_m": 7.0,
        "fix_quality": 1,
        "num_sats": 8,
    },
    # Trees and buildings along the sidewalk (§2.9 left sidewalk, §2.11): frequent jumps up to 30 m.
    "urban": {
        "bias_sigma_m": 2.0,
        "wander_sigma_m": 1.2,
        "wander_tau_s": 300.0,
        "noise_sigma_m": 0.05,
        "jump_rate_hz": 1.0 / 90.0,
        "jump_min_m": 3.0,
        "jump_max_m": 30.0,
        "dropout_rate_hz": 1.0 / 600.0,
        "hdop": 1.6,
        "uere_m": 3.0,
        "num_sats": 7,
    },
    # The "precise device used only occasionally" of §3.7.4: RTK fixed, centimetres.
    "rtk": {
        "bias_sigma_m": 0.012,
        "bias_tau_s": 600.0,
        "wander_sigma_m": 0.006,
        "wander_tau_s": 60.0,
        "noise_sigma_m": 0.006,
        "jump_rate_hz": 0.0,
        "jump_min_m": 0.05,
        "jump_max_m": 0.1,
        "shadow_noise_gain": 2.0,
        "shadow_jump_gain": 0.0,
        "hdop": 0.7,
        "uere_m": 0.02,
        "fix_quality": 4,
        "num_sats": 12,
        "speed_sigma_m_s": 0.01,
        "minute_decimals": 7,
    },
}

PRESET_FIGURES: dict[str, str] = {
    # measured: .venv/bin/python -m wheelenv.sensors.gps --calibrate (8 receivers x 24 h, 5 Hz, shadow 0)
    "gps18-waas": "RMS 2.45 m, p95 4.35 m, 4.0 jumps/h, ~5 cm between parked readings",
    "gps18-nowaas": "RMS 9.96 m, p95 18.0 m, 6.2 jumps/h, 12 cm between parked readings",
    "urban": "RMS 5.51 m, p95 10.2 m, 35 jumps/h, 0.7 % of epochs without fix, 11 cm between readings",
    "rtk": "RMS 0.021 m, p95 0.036 m, no jumps, 1.1 cm between parked readings",
}


def gps_preset(name: str) -> GpsErrorConf:
    """The named error preset; measured figures at shadow 0 (8 receivers x 24 h):

    * ``gps18-waas``: RMS 2.45 m, p95 4.35 m, 4.0 jumps/h (the default GpsErrorConf);
    * ``gps18-nowaas``: RMS 9.96 m, p95 18.0 m, 6.2 jumps/h;
    * ``urban``: RMS 5.51 m, p95 10.2 m, 35 jumps/h, 0.7 % epochs without fix;
    * ``rtk``: RMS 0.021 m, p95 0.036 m, no jumps.
    """
    if name not in _PRESETS:
        raise ConfigError(f"unknown GPS preset {name!r}; choose one of {', '.join(_PRESETS)}")
    return from_mapping(GpsErrorConf, _PRESETS[name], where=f"gps preset {name}")
