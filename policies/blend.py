"""``blend``: linear policy blending of the user's stick and the autonomy (Dragan & Srinivasa 2013).

Dragan & Srinivasa, "A policy-blending formalism for shared control" (IJRR 2013): the executed command
is ``(1 - α) user + α autonomy``, with α either fixed or an arbitration function of the confidence that
the autonomy's prediction matches what the user wants. Here the autonomy has one prediction (the
route's navigator), so:

* ``fixed`` (default, α = 0.5): the plain linear blend. A released stick still yields α x the
  navigator's command (the chair creeps on at half speed), as the formalism implies.
* ``confidence``: confidence c = 1 - ‖u - a‖ / (‖u‖ + ‖a‖) of the user command u and the autonomy
  command a, both normalised by the stick's full scale (c = 1 when they agree, 0 when opposed or the
  stick is released), and α = alpha x clip((c - c_low) / (c_high - c_low), 0, 1) (their "timid to
  aggressive" linear arbitration ramp).

Both run through :class:`policies.contract.SharedAutonomy` (the classical stack, the blend/residual
contract and the safety shield), so this policy and SharedControl-v0 with :meth:`BlendPolicy.act` execute
the same code. :class:`SharedPolicy` is the base for any policy that maps the contract's observation to
its action (the learned residual policy subclasses it).
"""

from __future__ import annotations

import abc
import math
from typing import Any, Literal

import numpy as np

from classic.errors import ConfigError
from classic.navigation.route import Route
from classic.types import Command, Frame, Pose2D
from policies.base import Policy
from policies.contract import SharedAutonomy, SharedConf


class SharedPolicy(Policy):
    """A Policy that runs :class:`SharedAutonomy` and chooses the contract's action from its observation."""

    name = "shared"

    def __init__(self, conf: SharedConf | None = None):
        self.core = SharedAutonomy(conf)
        self._info: dict[str, Any] = {}

    @abc.abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action (Box(-1, 1, (3,))) for the observation (policies.contract.OBS_FIELDS)."""

    def reset(self, route: Route, start: Pose2D, t_s: float = 0.0) -> None:
        self.core.reset(route, start, t_s)
        self._info = {}

    def step(self, frame: Frame) -> Command:
        obs = self.core.observe(frame)
        cmd = self.core.command(self.act(obs))
        d = self.core.last_decision
        self._info = {
            "alpha": self.core.last_blend.alpha,
            "shield": self.core.shield_active,
            "active": d.active if d is not None else "blend",
        }
        return cmd

    def step_info(self) -> dict[str, Any]:
        return dict(self._info)


class BlendPolicy(SharedPolicy):
    """Linear blending with a fixed α or the confidence arbitration (module docstring)."""

    name = "blend"

    def __init__(
        self,
        alpha: float = 0.5,
        arbitration: Literal["fixed", "confidence"] = "fixed",
        c_low: float = 0.3,
        c_high: float = 0.9,
        conf: SharedConf | None = None,
    ):
        if not 0.0 <= alpha <= 1.0:
            raise ConfigError(f"BlendPolicy alpha must be in [0, 1], got {alpha!r}")
        if arbitration not in ("fixed", "confidence"):
            raise ConfigError(f"BlendPolicy arbitration must be fixed or confidence, got {arbitration!r}")
        if not 0.0 <= c_low < c_high <= 1.0:
            raise ConfigError("BlendPolicy needs 0 <= c_low < c_high <= 1")
        super().__init__(conf)
        self.alpha, self.arbitration, self.c_low, self.c_high = alpha, arbitration, c_low, c_high

    def weight(self, obs: np.ndarray) -> float:
        """α for this observation (stick = obs[0:2], autonomy command / full stick = obs[2:4])."""
        if self.arbitration == "fixed":
            return self.alpha
        deadband = self.core.conf.contract.deadband
        u = (float(obs[0]), float(obs[1])) if math.hypot(obs[0], obs[1]) > deadband else (0.0, 0.0)
        a = (float(obs[2]), float(obs[3]))
        den = math.hypot(*u) + math.hypot(*a)
        c = 1.0 - math.hypot(u[0] - a[0], u[1] - a[1]) / den if den > 1e-9 and math.hypot(*u) > 0 else 0.0
        ramp = min(max((c - self.c_low) / (self.c_high - self.c_low), 0.0), 1.0)
        return self.alpha * ramp

    def act(self, obs: np.ndarray) -> np.ndarray:
        """SharedControl-v0 adapter: α from :meth:`weight`, no residual."""
        return np.array([2.0 * self.weight(obs) - 1.0, 0.0, 0.0], np.float32)
