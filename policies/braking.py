"""A hand-written residual: brake near hazards. The baseline a learned residual must beat.

It is a :class:`policies.residual.ResidualModel` that reads only the contract's observation
(:data:`policies.contract.OBS_FIELDS`): when the nearest detected obstacle or drop (any sector) is within
``near_m``, or a curb margin (MRDD or MRDG) is below ``margin_m``, it takes ``dv_m_s`` off the executed
speed (``Δv = -dv_m_s``), and does nothing otherwise. α stays the classical arbitration's, Δω = 0. With
the shield on top this is the classical stack driving more slowly near anything it has seen: the speed
regulation near obstacles of Nav2's Regulated Pure Pursuit, reduced to one step.

It exists to measure the residual's headroom within the contract's bounds (Δv ≥ -0.3 m/s): what a
policy could gain by braking alone, with no learning (``wheelnav evaluate --controllers classical,brake``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from classic.errors import ConfigError
from policies.contract import OBS_INDEX, SECTORS, ContractConf
from policies.residual import ResidualConf, ResidualModel, action_spec

_SECTORS = [OBS_INDEX[f"{kind}_{k}"] for kind in ("positive", "negative") for k in range(SECTORS)]


@dataclass(frozen=True)
class BrakeConf:
    """When and how much the rule brakes (SI units)."""

    near_m: float = 2.0
    """A detected obstacle or drop nearer than this (m, from the axle) brakes."""
    margin_m: float = 0.3
    """A curb margin (MRDD or MRDG) below this (m) brakes."""
    dv_m_s: float = 0.3
    """Speed taken off while braking (m/s); at most the contract's ``dv_max_m_s``."""

    def __post_init__(self) -> None:
        if not (self.near_m >= 0.0 and self.margin_m >= 0.0 and self.dv_m_s >= 0.0):
            raise ConfigError(f"BrakeConf values must be >= 0, got {self}")


class BrakingModel(ResidualModel):
    """``delta(obs)``: (0, -dv / dv_max, 0) near a hazard, else zeros (module docstring)."""

    backend = "rule"

    def __init__(self, conf: BrakeConf | None = None, contract: ContractConf | None = None):
        self.conf = conf or BrakeConf()
        self.contract = contract or ContractConf()
        if self.conf.dv_m_s > self.contract.dv_max_m_s:
            raise ConfigError(
                f"BrakeConf.dv_m_s {self.conf.dv_m_s} exceeds the contract's residual bound "
                f"{self.contract.dv_max_m_s} m/s"
            )
        self.spec = action_spec(self.contract, ResidualConf(deadband=self.contract.deadband))
        self.path = Path("brake-near-hazards")

    def braking(self, obs: np.ndarray) -> bool:
        """True when the observation shows a hazard within ``near_m`` or a margin below ``margin_m``."""
        c, k = self.conf, self.contract
        nearest_m = float(np.min(obs[_SECTORS])) * k.obstacle_range_m
        margin_m = min(float(obs[OBS_INDEX["mrdd"]]), float(obs[OBS_INDEX["mrdg"]])) * k.margin_scale_m
        return nearest_m < c.near_m or margin_m < c.margin_m

    def delta(self, obs: np.ndarray) -> np.ndarray:
        dv = -self.conf.dv_m_s / self.contract.dv_max_m_s if self.braking(np.asarray(obs)) else 0.0
        return np.array([0.0, dv, 0.0], np.float32)


__all__ = ["BrakeConf", "BrakingModel"]
