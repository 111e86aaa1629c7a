"""``classical`` and ``autonomous``: the thesis' ClassicalController (classic.controller) as a Policy.

``classical`` runs it in the semi-autonomous mode (§C.3): a deflected stick drives, the navigator
(NavPointToPoint) otherwise, the near-obstacle and curb reflexes always on. ``autonomous`` runs the
navigator alone (the stick only advances the point list, §C.3): the thesis' test 3 (§3.8.3).

SharedControl-v0 adapter (:meth:`ClassicalPolicy.act`): α = 0 while the stick is deflected, 1 when it is
released, no residual; with the env's shield on (its default) this is the classical arbitration itself
(the shield is :func:`classic.arbitration.arbiter.arbitrate` on the executed command).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from classic.arbitration.arbiter import SAFETY_DECISIONS
from classic.controller import ClassicalController
from classic.controller_conf import ControllerConf
from classic.navigation.route import Route
from classic.types import Command, Frame, Pose2D
from policies.base import Policy


class ClassicalPolicy(Policy):
    """The ClassicalController: semi-autonomous (``classical``) or autonomous (``autonomous``) mode."""

    def __init__(self, conf: ControllerConf | None = None, mode: str = "semi_autonomous"):
        conf = conf or ControllerConf()
        self.conf = dataclasses.replace(conf, mode=mode)
        self.name = "classical" if mode == "semi_autonomous" else mode
        self.hands_off = mode == "autonomous"
        self.ctl = ClassicalController(self.conf)
        self._info: dict[str, Any] = {}

    def reset(self, route: Route, start: Pose2D, t_s: float = 0.0) -> None:
        self.ctl.reset(route, start, t_s)
        self._info = {}

    def step(self, frame: Frame) -> Command:
        cmd = self.ctl.step(frame)
        active = self.ctl.active
        if self.conf.mode == "autonomous":
            alpha = 1.0
        elif self.conf.mode == "manual":
            alpha = 0.0
        else:
            j = frame.joystick
            alpha = 0.0 if j is not None and not j.is_neutral(self.conf.arbiter.deadband) else 1.0
        # the arbiter names the priority; under "navigator" the autonomy's own source (navigator / wall)
        drives = self.ctl.autonomy_command.source if active == "navigator" else active
        self._info = {"alpha": alpha, "shield": active in SAFETY_DECISIONS, "active": active, "drives": drives}
        return cmd

    def step_info(self) -> dict[str, Any]:
        return dict(self._info)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """SharedControl-v0 adapter: α = 0 with the stick deflected (obs[0:2]), else 1; no residual."""
        if self.conf.mode == "autonomous":
            return np.array([1.0, 0.0, 0.0], np.float32)
        deflected = math.hypot(float(obs[0]), float(obs[1])) > self.conf.arbiter.deadband
        return np.array([-1.0 if deflected else 1.0, 0.0, 0.0], np.float32)
