"""Localisation: GPS projection and bias subtraction (§2.18-2.18.2), the thesis EKF (§3.3-3.6, App. A),
the project's improved EKF (GPS bias states, χ² gating, recovery) and the kidnapping restart (§3.7.2).

Everything works in the local ENU frame about the route datum (metres; heading rad CCW from east).
The controller sees one interface, :class:`Localizer`: ``reset``, ``predict``, ``update_gps``,
``estimate`` (and ``restart_from_gps``, ``anchor``), whichever ``LocalizerConf.kind`` is configured;
:func:`make_localizer` builds it. This module is the public entry point and re-exports the pieces:

* :mod:`classic.gps.bias` -- §2.18.2 bias subtraction (``BiasConf``, ``BiasSubtractor``, ``LocalFrame``,
  ``LocalizationError``);
* :mod:`classic.localization.conf` -- ``LocalizerConf`` and the GPS σ of a fix (``gps_sigma_m``);
* :mod:`classic.localization.base` -- the ``Localizer`` interface;
* :mod:`classic.localization.ekf_localizer` -- ``EkfLocalizer`` (thesis / improved, §3.3-3.7);
* :mod:`classic.localization.baselines` -- ``OdometryLocalizer``, ``GpsOnlyLocalizer``;
* :mod:`classic.localization.ekf` -- the filter cores (``PoseEkf``, ``FilterHistory``, ``UpdateRecord``).
"""

from __future__ import annotations

from classic.errors import ConfigError
from classic.gps.bias import BiasConf, BiasSubtractor, LocalFrame, LocalizationError
from classic.localization.base import Localizer
from classic.localization.baselines import GpsOnlyLocalizer, OdometryLocalizer
from classic.localization.conf import LocalizerConf, gps_sigma_m
from classic.localization.ekf import FilterHistory, PoseEkf, UpdateRecord
from classic.localization.ekf_localizer import EkfLocalizer


def make_localizer(conf: LocalizerConf | dict | None, frame: LocalFrame) -> Localizer:
    """Build the localiser ``conf.kind`` names (a mapping goes through classic.config.from_mapping)."""
    if not isinstance(conf, LocalizerConf):
        from classic.config import from_mapping

        conf = from_mapping(LocalizerConf, conf)
    if conf.kind in ("thesis", "improved"):
        return EkfLocalizer(conf, frame)
    if conf.kind == "odometry":
        return OdometryLocalizer(conf, frame)
    if conf.kind in ("raw_gps", "bias_gps"):
        return GpsOnlyLocalizer(conf, frame)
    raise ConfigError(f"LocalizerConf.kind: unknown localiser {conf.kind!r}")


__all__ = [
    "BiasConf",
    "BiasSubtractor",
    "EkfLocalizer",
    "FilterHistory",
    "GpsOnlyLocalizer",
    "LocalFrame",
    "LocalizationError",
    "Localizer",
    "LocalizerConf",
    "OdometryLocalizer",
    "PoseEkf",
    "UpdateRecord",
    "gps_sigma_m",
    "make_localizer",
]
