"""The chair's last line of defence in the simulated loop: deploy's safety supervisor and final limiter.

On the chair (``deploy.runtime.ChairRuntime.tick``) every tick reads the sensors, asks
:class:`deploy.safety.SafetySupervisor` what the chair may do, withholds an implausible fix from the
controller, runs the controller, and sends its command through :class:`deploy.limiter.CommandLimiter`
(speed, acceleration, jerk, emergency deceleration; :func:`deploy.safety.final_command`). The simulator
does the same, with the same classes and the same ``chair.yaml`` sections (``limiter:``, ``safety:``):
:meth:`LastLine.check` on each new :class:`~classic.types.Frame` (before the controller sees it),
:meth:`LastLine.limit` on each command (before the motors).

What the supervisor sees in simulation: the frame's joystick, laser time and ranges (stale / frozen
laser), GPS fix (staleness, HDOP, jumps against odometry, the route corridor) and odometry, and the
controller's localiser estimate when the caller passes it (position σ). The simulated devices have no
health line of their own: they are healthy unless a test or a fault says otherwise (``health_ok``).

Start-up: an episode begins with the chair already armed (the start-up checks, stick neutral and a
first fix, are what the chair does before its first metre; the simulated user deflects the stick from
the first tick). After a stop the supervisor holds the chair until every fault has cleared *and* the
stick reads neutral, as on the chair.

``LastLineConf.enabled = False`` (``--no-last-line`` on ``wheelnav sim`` / ``evaluate``,
``env.last_line.enabled: false`` in a training config) leaves the commands and frames as the
controller made them; every evaluation record says which (``last_line``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from classic.errors import ConfigError
from classic.types import Command, Estimate, Frame
from deploy.limiter import CommandLimiter, LimiterConf
from deploy.safety import Decision, SafetyConf, SafetyInputs, SafetySupervisor, final_command

HEALTHY = {"gps": True, "laser": True, "drive": True}
"""The simulated devices' health (no serial line to lose)."""


@dataclass(frozen=True)
class LastLineConf:
    """The supervisor and limiter of the simulated loop: ``chair.yaml``'s ``limiter`` and ``safety``."""

    enabled: bool = True
    """Off: commands reach the simulated motors as the controller made them (say so in the record)."""
    limiter: LimiterConf = field(default_factory=LimiterConf)
    safety: SafetyConf = field(default_factory=SafetyConf)
    mode: str = "semi_autonomous"
    """The control mode the supervisor assumes (its dead-man is on in ``manual`` only, ``deadman: auto``)."""

    def check_period(self, control_dt_s: float) -> None:
        """The limiter's period must be the loop's (as ``chair.yaml``'s ``period_s``)."""
        if self.enabled and not math.isclose(self.limiter.dt_s, control_dt_s):
            raise ConfigError(
                f"last_line.limiter.dt_s ({self.limiter.dt_s} s) must equal the control period ({control_dt_s} s)"
            )


class LastLine:
    """Per episode: ``check(frame) -> frame`` every tick, ``limit(command) -> command`` every command."""

    def __init__(self, conf: LastLineConf, route_xy_m: np.ndarray | None = None, frame=None):
        self.conf = conf
        self.limiter = CommandLimiter(conf.limiter)
        self.supervisor = SafetySupervisor(conf.safety, conf.mode, route_xy_m, frame)
        self.supervisor.armed = True  # the episode starts after the start-up checks (module doc)
        self.decision: Decision | None = None
        self.sent: Command | None = None
        """The last command sent to the motors."""
        self.health_ok: Mapping[str, bool] = HEALTHY
        """Device health the supervisor reads (a test or a fault may mark one down)."""

    def check(self, frame: Frame, estimate: Estimate | None = None) -> Frame:
        """The supervisor's decision on ``frame``; the frame the controller may see (implausible fix withheld)."""
        laser = frame.laser
        self.decision = d = self.supervisor.update(
            SafetyInputs(
                frame.t_s,
                self.health_ok,
                frame.joystick,
                None if laser is None else laser.t_s,
                frame.gps,
                frame.odometry,
                frame.estop,
                estimate,
                None if laser is None else laser.ranges_m,
            )
        )
        if frame.gps is not None and not d.gps_usable:
            return dataclasses.replace(frame, gps=None, gps_withheld=frame.gps)
        return frame

    def limit(self, command: Command) -> Command:
        """The command the motors get this tick (before any decision: the limiter alone)."""
        if self.decision is None:
            self.sent = self.limiter.step(command)
        else:
            self.sent = final_command(self.decision, self.limiter, command)
        return self.sent

    def info(self) -> dict:
        """The supervisor's state and reasons at the last check and the limiter's last output (before
        the simulated motor controller's own ramp, ``ChairConf.max_accel_m_s2``), for ``info``."""
        d, sent = self.decision, self.sent
        return {
            "safety_state": d.state if d is not None else "run",
            "safety_reasons": d.reasons if d is not None else (),
            "sent_v_m_s": sent.v_m_s if sent is not None else 0.0,
            "sent_omega_rad_s": sent.omega_rad_s if sent is not None else 0.0,
        }


def controller_estimate(controller) -> Estimate | None:
    """The localiser estimate a controller or policy exposes (``estimate``, as the deploy runtime looks
    for it, or its classical stack's: ``ctl`` / ``core.ctl`` / ``policy``), None if none."""
    for obj in (controller, getattr(controller, "policy", None)):
        ctl = getattr(obj, "ctl", None) or getattr(getattr(obj, "core", None), "ctl", None)
        for holder in (obj, ctl):
            estimate = getattr(holder, "estimate", None)
            if isinstance(estimate, Estimate):
                return estimate
    return None
