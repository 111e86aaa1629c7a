"""A hand-written residual that copies the classical stack: what the contract can express, shield off.

:class:`ImitationModel` is a :class:`policies.residual.ResidualModel` that reads only the contract's
observation (:data:`policies.contract.OBS_FIELDS`): the stick, the navigator's command and the classical
arbitration's command (reflexes and swept guard included). It returns the action whose executed command
comes nearest to the classical one within the contract's bounds: the blend weight α in [0, 1] that
brings ``(1 - α) user + α autonomy`` nearest to it (least squares over v and ω), then the residual that
closes the rest, clipped to ±``dv_max_m_s`` and ±``domega_max_rad_s``.

With the shield off (``imitate-noshield``), every safety reaction of the chair has to pass through the
contract's action. It is the best any policy could do by imitating the classical stack exactly, so it
bounds from above what a learned residual can learn by itself (issue 6's "shield off beats blend").
Where the user and the navigator both drive forward at 0.7 m/s, Δv ≥ -0.3 m/s cannot stop the chair
at a drop; this baseline measures how often that decides an episode (``imitate-noshield-brake`` and
``-full`` widen the bounds; the README's evaluation section has the figures).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from classic.types import Joystick
from policies.contract import OBS_INDEX, ContractConf, user_command
from policies.residual import ResidualConf, ResidualModel, base_action

_STICK = (OBS_INDEX["stick_forward"], OBS_INDEX["stick_turn"])
_AUTO = (OBS_INDEX["autonomy_v"], OBS_INDEX["autonomy_omega"])
_CLASSICAL = (OBS_INDEX["classical_v"], OBS_INDEX["classical_omega"])


class ImitationModel(ResidualModel):
    """``delta(obs)``: the correction that makes the executed command the classical one, within bounds."""

    backend = "rule"

    def __init__(self, contract: ContractConf | None = None, residual: ResidualConf | None = None):
        self.contract = contract or ContractConf()
        self.residual = residual or ResidualConf(deadband=self.contract.deadband)
        self.path = Path("imitate-classical")

    def action(self, obs: np.ndarray) -> np.ndarray:
        """The contract action (float32 (3,)) nearest to the classical command (module docstring)."""
        c = self.contract
        scale = np.array([c.v_full_m_s, c.omega_full_rad_s])
        u = user_command(Joystick(0.0, float(obs[_STICK[0]]), float(obs[_STICK[1]])), c)
        user = np.array([u.v_m_s, u.omega_rad_s])
        auto = np.array([obs[_AUTO[0]], obs[_AUTO[1]]], float) * scale
        target = np.array([obs[_CLASSICAL[0]], obs[_CLASSICAL[1]]], float) * scale
        gap = auto - user
        den = float(gap @ gap)
        alpha = 0.0 if den < 1e-12 else min(max(float((target - user) @ gap) / den, 0.0), 1.0)
        rest = target - ((1.0 - alpha) * user + alpha * auto)
        dv = min(max(rest[0], -c.dv_max_m_s), c.dv_max_m_s)
        dw = min(max(rest[1], -c.domega_max_rad_s), c.domega_max_rad_s)
        return np.array([2.0 * alpha - 1.0, dv / c.dv_max_m_s, dw / c.domega_max_rad_s], np.float32)

    def delta(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        return self.action(obs) - base_action(obs, self.residual)


__all__ = ["ImitationModel"]
