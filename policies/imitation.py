"""A hand-written residual that copies the classical stack: what the contract can express, shield off.

:class:`ImitationModel` is a :class:`policies.residual.ResidualModel` that reads only the contract's
observation (:data:`policies.contract.OBS_FIELDS`): the stick, the navigator's command and the classical
arbitration's command (reflexes and swept guard included). It returns the action whose executed command
comes nearest to the classical one within the contract's bounds (:func:`policies.contract.nearest_action`,
preferring the base arbitration's α: 0 while the stick is deflected, 1 when released). The same action
is the ``imitate`` base of a learned residual (:mod:`policies.residual`).

With the shield off (``imitate-noshield``), every safety reaction of the chair has to pass through the
contract's action. It is the best any policy could do by imitating the classical stack exactly, and
the untrained policy of a residual on the ``imitate`` base (the target "with the shield off, beat blend").
Where the user and the navigator both drive forward at 0.7 m/s, Δv ≥ -0.3 m/s cannot stop the chair
at a drop; this baseline measures how often that decides an episode (docs/experiments.md has the
figures, with those of wider bounds).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from policies.contract import ContractConf
from policies.residual import ResidualConf, ResidualModel, action_spec, base_action


class ImitationModel(ResidualModel):
    """``delta(obs)``: the correction that makes the executed command the classical one, within bounds."""

    backend = "rule"

    def __init__(self, contract: ContractConf | None = None, residual: ResidualConf | None = None):
        self.contract = contract or ContractConf()
        self.residual = residual or ResidualConf(deadband=self.contract.deadband)
        self._imitate = dataclasses.replace(self.residual, base="imitate")
        self.spec = action_spec(self.contract, self.residual)
        self.path = Path("imitate-classical")

    def action(self, obs: np.ndarray) -> np.ndarray:
        """The contract action (float32 (3,)) nearest to the classical command: the ``imitate`` base's."""
        return base_action(np.asarray(obs, np.float32), self._imitate, self.contract)

    def delta(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        return self.action(obs) - base_action(obs, self.residual, self.contract)


__all__ = ["ImitationModel"]
