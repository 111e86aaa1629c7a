"""Named users and random users for training, with a held-out pool never used in training.

The ``train`` and ``heldout`` pools differ in both the impairment combinations they draw and the
parameter interval of every impairment parameter (:data:`PARAM_RANGES`; the intervals are disjoint), so
an evaluation on ``heldout`` users measures generalisation to unseen people.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Literal

import numpy as np

from classic.config import from_mapping
from classic.errors import ConfigError
from wheelenv.users.impairments import (
    DriftConf,
    DropoutConf,
    InattentionConf,
    LagConf,
    LaggyPilotConf,
    MisjudgeConf,
    NoisyPilotConf,
    SpasmConf,
    TremorConf,
)
from wheelenv.users.perception import LowVisionConf
from wheelenv.users.user import UserConf

PRESETS: dict[str, UserConf] = {
    "cooperative": UserConf("cooperative"),
    "tremor": UserConf("tremor", tremor=TremorConf()),
    "laggy": UserConf("laggy", lag=LagConf()),
    "drift": UserConf("drift", drift=DriftConf()),
    "inattentive": UserConf("inattentive", inattention=InattentionConf()),
    "spastic": UserConf("spastic", spasm=SpasmConf()),
    "dropout": UserConf("dropout", dropout=DropoutConf()),
    "noisy-pilot": UserConf("noisy-pilot", noisy_pilot=NoisyPilotConf()),
    "laggy-pilot": UserConf("laggy-pilot", laggy_pilot=LaggyPilotConf()),
    "low-vision": UserConf("low-vision", low_vision=LowVisionConf()),
    "misjudging": UserConf("misjudging", misjudge=MisjudgeConf()),
    "impaired": UserConf(
        "impaired",
        lag=LagConf(0.5),
        drift=DriftConf(0.08),
        inattention=InattentionConf(mean_attentive_s=12.0, mean_spell_s=1.0),
        tremor=TremorConf(amplitude=0.1),
        dropout=DropoutConf(rate_hz=0.02),
    ),
}
"""The named users (defaults of each impairment conf; ``impaired`` is a milder mixture of five). Every
one sees the sidewalk and drives round what they notice (``perception``, ``driver``)."""


def preset(name: str) -> UserConf:
    """The named user; raises ConfigError naming the valid names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown user preset {name!r}; valid: {', '.join(PRESETS)}") from None


Pool = Literal["train", "heldout"]

COMBOS: dict[str, tuple[tuple[str, ...], ...]] = {
    "train": (
        (),
        ("tremor",),
        ("lag",),
        ("drift",),
        ("inattention",),
        ("spasm",),
        ("dropout",),
        ("noisy_pilot",),
        ("laggy_pilot",),
        ("drift", "tremor"),
        ("lag", "inattention"),
        ("laggy_pilot", "drift"),
        ("low_vision",),
        ("misjudge",),
        ("low_vision", "tremor"),
    ),
    "heldout": (
        ("lag", "drift", "inattention", "tremor", "dropout"),
        ("lag", "tremor"),
        ("laggy_pilot", "spasm"),
        ("drift", "noisy_pilot"),
        ("inattention", "dropout"),
        ("low_vision", "misjudge", "lag"),
        ("low_vision", "inattention"),
        ("misjudge", "drift", "tremor"),
    ),
}
"""Impairment combinations each pool draws from (disjoint between pools)."""

PARAM_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "train": {
        "tremor.amplitude": (0.05, 0.20),
        "tremor.low_hz": (3.0, 4.0),
        "tremor.high_hz": (6.0, 7.5),
        "lag.delay_s": (0.3, 0.9),
        "drift.abs_turn_bias": (0.03, 0.12),
        "inattention.mean_attentive_s": (6.0, 15.0),
        "inattention.mean_spell_s": (0.5, 1.5),
        "spasm.rate_hz": (0.02, 0.08),
        "dropout.rate_hz": (0.01, 0.04),
        "noisy_pilot.prob": (0.1, 0.3),
        "laggy_pilot.prob": (0.3, 0.7),
        "low_vision.range_factor": (0.6, 0.85),
        "low_vision.extra_reaction_s": (0.2, 0.6),
        "low_vision.miss_flush_prob": (0.05, 0.2),
        "low_vision.miss_edge_prob": (0.05, 0.2),
        "misjudge.abs_clearance_bias_m": (0.03, 0.08),
    },
    "heldout": {
        "tremor.amplitude": (0.22, 0.30),
        "tremor.low_hz": (4.2, 5.0),
        "tremor.high_hz": (7.8, 9.0),
        "lag.delay_s": (1.0, 1.5),
        "drift.abs_turn_bias": (0.14, 0.20),
        "inattention.mean_attentive_s": (3.0, 5.5),
        "inattention.mean_spell_s": (1.7, 3.0),
        "spasm.rate_hz": (0.09, 0.15),
        "dropout.rate_hz": (0.05, 0.08),
        "noisy_pilot.prob": (0.35, 0.45),
        "laggy_pilot.prob": (0.75, 0.9),
        "low_vision.range_factor": (0.3, 0.55),
        "low_vision.extra_reaction_s": (0.7, 1.5),
        "low_vision.miss_flush_prob": (0.25, 0.5),
        "low_vision.miss_edge_prob": (0.25, 0.5),
        "misjudge.abs_clearance_bias_m": (0.1, 0.2),
    },
}
"""Interval of each impairment parameter per pool (disjoint between pools)."""


def _build(name: str, rng: np.random.Generator, r: dict[str, tuple[float, float]]):
    def u(key: str) -> float:
        return float(rng.uniform(*r[key]))

    if name == "tremor":
        return TremorConf(band_hz=(u("tremor.low_hz"), u("tremor.high_hz")), amplitude=u("tremor.amplitude"))
    if name == "lag":
        return LagConf(u("lag.delay_s"))
    if name == "drift":
        return DriftConf(turn_bias=u("drift.abs_turn_bias") * (1.0 if rng.random() < 0.5 else -1.0))
    if name == "inattention":
        hold = "last" if rng.random() < 0.5 else "centre"
        return InattentionConf(u("inattention.mean_attentive_s"), u("inattention.mean_spell_s"), hold)
    if name == "spasm":
        return SpasmConf(rate_hz=u("spasm.rate_hz"))
    if name == "dropout":
        return DropoutConf(rate_hz=u("dropout.rate_hz"))
    if name == "noisy_pilot":
        return NoisyPilotConf(u("noisy_pilot.prob"))
    if name == "laggy_pilot":
        return LaggyPilotConf(u("laggy_pilot.prob"))
    if name == "low_vision":
        keys = ("range_factor", "extra_reaction_s", "miss_flush_prob", "miss_edge_prob")
        return LowVisionConf(*(u(f"low_vision.{k}") for k in keys))
    if name == "misjudge":
        return MisjudgeConf(-u("misjudge.abs_clearance_bias_m"))
    raise ConfigError(f"unknown impairment {name!r}")


def sample_user(rng: np.random.Generator, pool: Pool = "train") -> UserConf:
    """A random user from ``pool``: a combination of :data:`COMBOS` with parameters from its ranges.

    The intent itself also varies a little (cruise 0.7-1.0 m/s, lookahead 1.2-2.0 m) in both pools.
    """
    if pool not in COMBOS:
        raise ConfigError(f"unknown user pool {pool!r}; valid: train, heldout")
    combo = COMBOS[pool][int(rng.integers(len(COMBOS[pool])))]
    ranges = PARAM_RANGES[pool]
    parts = {name: _build(name, rng, ranges) for name in combo}
    base = UserConf(name=f"{pool}:{'+'.join(combo) or 'cooperative'}", **parts)
    intent = replace(base.intent, cruise_m_s=float(rng.uniform(0.7, 1.0)), lookahead_m=float(rng.uniform(1.2, 2.0)))
    return replace(base, intent=intent)


def user_params(conf: UserConf) -> dict[str, float]:
    """The sampled impairment parameters of ``conf`` under the keys of :data:`PARAM_RANGES`."""
    out: dict[str, float] = {}
    if conf.tremor:
        out["tremor.amplitude"] = conf.tremor.amplitude
        out["tremor.low_hz"], out["tremor.high_hz"] = conf.tremor.band_hz
    if conf.lag:
        out["lag.delay_s"] = conf.lag.delay_s
    if conf.drift:
        out["drift.abs_turn_bias"] = abs(conf.drift.turn_bias)
    if conf.inattention:
        out["inattention.mean_attentive_s"] = conf.inattention.mean_attentive_s
        out["inattention.mean_spell_s"] = conf.inattention.mean_spell_s
    if conf.spasm:
        out["spasm.rate_hz"] = conf.spasm.rate_hz
    if conf.dropout:
        out["dropout.rate_hz"] = conf.dropout.rate_hz
    if conf.noisy_pilot:
        out["noisy_pilot.prob"] = conf.noisy_pilot.prob
    if conf.laggy_pilot:
        out["laggy_pilot.prob"] = conf.laggy_pilot.prob
    if conf.low_vision:
        for key in ("range_factor", "extra_reaction_s", "miss_flush_prob", "miss_edge_prob"):
            out[f"low_vision.{key}"] = getattr(conf.low_vision, key)
    if conf.misjudge:
        out["misjudge.abs_clearance_bias_m"] = abs(conf.misjudge.clearance_bias_m)
    return out


def users_from_file(path) -> tuple[UserConf | str, ...]:
    """The users of a YAML list file: each entry a preset name, ``train`` / ``heldout`` (a random user
    of that pool per episode) or a mapping of :class:`UserConf`'s fields (impairments as mappings of
    their confs' fields). ConfigError (one line) on a bad file, entry, key or value."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"users file {path}: cannot read it ({' '.join(str(exc).split())})") from exc
    if not isinstance(data, list) or not data:
        raise ConfigError(f"users file {path}: expected a non-empty YAML list of users")
    return tuple(user_entry(entry, f"{path}[{i}]") for i, entry in enumerate(data))


def user_entry(entry, where: str = "user") -> UserConf | str:
    """One user entry: a name (kept as given for the pools) or a mapping of UserConf fields."""
    if isinstance(entry, str):
        if entry in ("train", "heldout"):
            return entry
        try:
            return preset(entry)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    if isinstance(entry, dict):
        if "name" not in entry:
            raise ConfigError(f"{where}: a user mapping needs a name")
        return from_mapping(UserConf, entry, where=f"{where} ({entry['name']})")
    raise ConfigError(f"{where}: expected a preset name or a mapping of user fields, got {type(entry).__name__}")
