"""``manual``: the user's joystick passes straight through, scaled like the users module documents.

v = forward x ``v_full_m_s`` (1.0 m/s at full stick), ω = turn x ``omega_full_rad_s`` (1.0 rad/s); no
safety reflex, no navigator: the thesis' manual test 2 (§3.8.2) and the lower baseline of shared control.
In SharedControl-v0 its adapter is α = 0 with no residual (there the shield still applies unless off).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from classic.errors import ConfigError
from classic.navigation.route import Route
from classic.types import Command, Frame, Pose2D
from policies.base import Policy


class ManualPolicy(Policy):
    """Joystick pass-through: v = forward x v_full (m/s), ω = turn x ω_full (rad/s)."""

    name = "manual"

    def __init__(self, v_full_m_s: float = 1.0, omega_full_rad_s: float = 1.0):
        if not (v_full_m_s > 0.0 and omega_full_rad_s > 0.0):
            raise ConfigError("ManualPolicy full-stick speeds must be > 0")
        self.v_full_m_s = v_full_m_s
        self.omega_full_rad_s = omega_full_rad_s

    def reset(self, route: Route, start: Pose2D, t_s: float = 0.0) -> None:
        pass

    def step(self, frame: Frame) -> Command:
        j = frame.joystick
        if j is None or not (math.isfinite(j.forward) and math.isfinite(j.turn)):
            return Command.stop("joystick")
        return Command(j.forward * self.v_full_m_s, j.turn * self.omega_full_rad_s, "joystick")

    def step_info(self) -> dict[str, Any]:
        return {"alpha": 0.0, "shield": False, "active": "joystick"}

    def act(self, obs: np.ndarray) -> np.ndarray:
        """SharedControl-v0 adapter: α = 0, no residual."""
        return np.array([-1.0, 0.0, 0.0], np.float32)
