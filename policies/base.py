"""The controller interface every baseline and learned policy implements: Frame in, Command out at 10 Hz.

A :class:`Policy` is what the simulator (``wheelenv``), the evaluation harness (``train.evaluation.evaluate``) and
the deploy runtime drive alike (docs/architecture.md, "The one idea")::

    policy.reset(route, start, t_s)      # new episode: the GPX route (ENU about its datum), known start
    cmd = policy.step(frame)             # every tick: classic.types.Frame -> classic.types.Command

``name`` is the registry name. ``step_info()`` optionally reports what the last step did (which layer
decided, the blend weight, whether a safety reflex overrode the command) for metrics; the default
reports nothing.
"""

from __future__ import annotations

import abc
from typing import Any

from classic.navigation.route import Route
from classic.types import Command, Frame, Pose2D


class Policy(abc.ABC):
    """A shared-control policy: ``reset(route, start, t_s)`` then ``step(frame) -> Command``."""

    name: str = "policy"
    hands_off: bool = False
    """True for a mode the user starts and then lets go of (``autonomous``, §3.8.3): the harness gives it a
    released stick after the start (train.evaluation.evaluate)."""

    @abc.abstractmethod
    def reset(self, route: Route, start: Pose2D, t_s: float = 0.0) -> None:
        """Start an episode on ``route`` from the known ``start`` pose (ENU m, rad) at time ``t_s`` (s)."""

    @abc.abstractmethod
    def step(self, frame: Frame) -> Command:
        """One 10 Hz tick: the command (v m/s, ω rad/s) for this frame."""

    def step_info(self) -> dict[str, Any]:
        """What the last :meth:`step` did, for metrics: ``alpha`` (authority given to the autonomy,
        0..1), ``shield`` (True when a safety reflex changed the command), ``active`` (deciding layer),
        ``drives`` (what produced the executed command: ``navigator``, ``wall``, a reflex ...)."""
        return {}


__all__ = ["Policy"]
