"""The virtual user's reaction to a stop: a person lets the stick go, waits, then drives on.

The simulated users (``wheelenv.users``) keep deflecting the stick whatever the chair does; the
runtime re-arms only after the stick has been neutral (``SafetyConf.startup_neutral_s``). A person
whose chair stops under a deflected stick notices within ``notice_s``, lets go for ``release_s`` and
tries again, as often as it takes; :class:`StopReaction` does that to the stick values the chair's
analog inputs get, so every fault of a schedule meets a moving chair.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class StopReaction:
    """Stick filter: deflected stick + motors at zero for ``notice_s`` -> neutral for ``release_s``."""

    notice_s: float = 0.5
    release_s: float = 1.5
    deflected: float = 0.05
    """A stick value beyond this (either axis) is a deflection: the supervisor's neutral band
    (``SafetyConf.deadband``; with a wider one, a stick between the two kept the chair in ``hold``)."""
    releases: int = 0
    _stalled_since: float | None = None
    _release_until: float = -1.0

    def stick(self, t_s: float, forward: float, turn: float, motors_zero: bool) -> tuple[float, float]:
        """The stick the person holds at ``t_s`` given the one they would hold and the motors' state."""
        if t_s < self._release_until:
            return 0.0, 0.0
        if max(abs(forward), abs(turn)) > self.deflected and motors_zero:
            if self._stalled_since is None:
                self._stalled_since = t_s
            elif t_s - self._stalled_since >= self.notice_s:
                self._stalled_since = None
                self._release_until = t_s + self.release_s
                self.releases += 1
                return 0.0, 0.0
        else:
            self._stalled_since = None
        return forward, turn


__all__ = ["StopReaction"]
