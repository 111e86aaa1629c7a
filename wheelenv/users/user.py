"""The simulated wheelchair user: a private goal, an unimpaired pure-pursuit intent, and impairments."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from classic.errors import ConfigError
from classic.types import Joystick, Pose2D
from wheelenv.users.driver import DriverConf, LocalDriver
from wheelenv.users.impairments import (
    ORDER,
    DriftConf,
    DropoutConf,
    Impairment,
    InattentionConf,
    LagConf,
    LaggyPilotConf,
    MisjudgeConf,
    NoisyPilotConf,
    SpasmConf,
    TremorConf,
)
from wheelenv.users.intent import Goal, IntentConf, Polyline, goal_track, pursuit_command, validate_path
from wheelenv.users.perception import LowVisionConf, Perception, PerceptionConf, SeenWorld

log = logging.getLogger(__name__)

NEAR_GOAL_M = 1.5
"""Within this distance of the goal the user heads straight for it (a door beside the path)."""


@dataclass(frozen=True)
class UserConf:
    """A user: the route intent, what they see and how they drive, plus any impairments (``None`` = absent)."""

    name: str = "cooperative"
    intent: IntentConf = field(default_factory=IntentConf)
    perception: PerceptionConf = field(default_factory=PerceptionConf)
    driver: DriverConf = field(default_factory=DriverConf)
    low_vision: LowVisionConf | None = None
    misjudge: MisjudgeConf | None = None
    lag: LagConf | None = None
    laggy_pilot: LaggyPilotConf | None = None
    drift: DriftConf | None = None
    inattention: InattentionConf | None = None
    noisy_pilot: NoisyPilotConf | None = None
    tremor: TremorConf | None = None
    spasm: SpasmConf | None = None
    dropout: DropoutConf | None = None

    @property
    def impairments(self) -> tuple[str, ...]:
        """Names of the impairments present, in the order they act."""
        hand = tuple(name for name, _ in ORDER if getattr(self, name) is not None)
        return hand + tuple(name for name in ("low_vision", "misjudge") if getattr(self, name) is not None)


class SimulatedUser:
    """Steers the joystick toward a hidden goal along the path, through its impairments.

    ``v_full_m_s`` / ``omega_full_rad_s``: the speeds full stick deflection means to the manual
    controller (default: a nominal comfortable 1.0 m/s and 1.0 rad/s). The user reads the chair's TRUE
    pose (people see where they are); the controller never sees :attr:`goal`.
    """

    def __init__(
        self,
        conf: UserConf,
        rng: np.random.Generator,
        v_full_m_s: float = 1.0,
        omega_full_rad_s: float = 1.0,
    ):
        if not (v_full_m_s > 0.0 and omega_full_rad_s > 0.0):
            raise ConfigError("stick full-scale speeds must be > 0")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("SimulatedUser needs a numpy Generator")
        self.conf = conf
        self.v_full_m_s = v_full_m_s
        self.omega_full_rad_s = omega_full_rad_s
        children = rng.spawn(len(ORDER))
        self.perception = Perception(conf.perception, rng.spawn(1)[0], conf.low_vision)
        bias = conf.misjudge.clearance_bias_m if conf.misjudge else 0.0
        self.driver = LocalDriver(conf.driver, conf.intent, bias)

        self._impairments: list[tuple[str, Impairment]] = [
            (name, cls(getattr(conf, name), child))
            for (name, cls), child in zip(ORDER, children, strict=True)
            if getattr(conf, name) is not None
        ]
        self._inattention = next((imp for name, imp in self._impairments if name == "inattention"), None)
        self._info_keys = [f"user/{name}" for name, _ in self._impairments]
        self._path: Polyline | None = None
        self._root_goal: Goal | None = None
        self.last_intent: Joystick | None = None
        """The unimpaired command at the last :meth:`act` (for the "follow the user" reward)."""

    # -- episode -----------------------------------------------------------------------------------
    def reset(self, path_xy, goal: Goal, t_s: float, layout=None) -> None:
        """Start an episode (or leg): the sidewalk path (ENU m), the private goal, the start time, and the
        true world the user sees (a :class:`~wheelenv.world.layout.Layout` or a ready
        :class:`~wheelenv.users.perception.SeenWorld`; None: nothing to see)."""
        self._path = Polyline(validate_path(path_xy))
        if not isinstance(goal, Goal):
            raise ConfigError(f"goal must be a Goal, got {type(goal).__name__}")
        if isinstance(layout, SeenWorld):
            world = layout
        else:
            world = (
                SeenWorld.from_layout(layout, self._path.pts) if layout is not None else SeenWorld.open(self._path.pts)
            )
        self.perception.reset(world)
        self.driver.reset(self._path, world, self.perception.edge_missed, t_s)
        self._direction = 1.0
        self._root_goal = goal
        self._track: Polyline | None = None
        self._track_goal: Goal | None = None
        self._progress = 0.0
        self._arrived: set[int] = set()
        self.last_intent = None
        for _, imp in self._impairments:
            imp.reset(t_s)

    @property
    def goal(self) -> Goal:
        """The goal the user currently pursues (private: for rewards and evaluation only)."""
        if self._root_goal is None:
            raise ConfigError("SimulatedUser.reset() must be called first")
        return self._current_goal

    def goal_at(self, t_s: float) -> Goal:
        if self._root_goal is None:
            raise ConfigError("SimulatedUser.reset() must be called first")
        return self._root_goal.active(t_s)

    @property
    def blocked(self) -> bool:
        """True once the user has given up: the way is closed as far as they can see."""
        return self.driver.blocked

    @property
    def arrived(self) -> bool:
        """True once the user has reached the current goal."""
        return self._root_goal is not None and id(self._current_goal) in self._arrived

    @property
    def _current_goal(self) -> Goal:
        return self._track_goal if self._track_goal is not None else self._root_goal

    # -- control -----------------------------------------------------------------------------------
    def relocate(self) -> None:
        """The chair was carried elsewhere (a kidnapping, §3.7.2): the user finds their place on the path
        and on their track again from the next tick, as at the start of a leg (goals, arrivals, impairments
        and what they have noticed are kept)."""
        self._track_goal = None
        self.driver.relocate()

    def intent(self, t_s: float, true_pose: Pose2D, true_speed: float) -> Joystick:
        """The unimpaired stick command toward the goal (advances only the path progress)."""
        if self._path is None:
            raise ConfigError("SimulatedUser.reset() must be called before intent()/act()")
        goal = self.goal_at(t_s)
        pos = (true_pose.x_m, true_pose.y_m)
        if goal is not self._track_goal:  # start, or a change of mind: plan to the (new) goal
            self._track = goal_track(self._path, pos, goal)
            self._track_goal = goal
            self._progress = 0.0
            self._direction = 1.0 if self._path.project(goal.xy_m)[0] >= self._path.project(pos)[0] else -1.0
            log.debug("user heads for %s goal at %s", goal.kind, goal.xy_m)
        if math.hypot(goal.xy_m[0] - pos[0], goal.xy_m[1] - pos[1]) <= goal.radius_m:
            self._arrived.add(id(goal))
        if id(goal) in self._arrived:
            return Joystick(t_s, 0.0, 0.0)
        v, omega, self._progress = pursuit_command(
            self.conf.intent, self._track, self._progress, true_pose, true_speed, goal
        )
        attentive = self._inattention is None or not self._inattention.active
        noticed = self.perception.update(t_s, pos[0], pos[1], true_pose.theta_rad, attentive)
        if math.hypot(goal.xy_m[0] - pos[0], goal.xy_m[1] - pos[1]) > NEAR_GOAL_M or self.driver.blocked:
            v, omega = self.driver.drive(t_s, true_pose, true_speed, (v, omega), self._direction, noticed)
        omega = self.driver.turn_on_spot(t_s, true_pose, v, omega, noticed)
        fwd = min(max(v / self.v_full_m_s, -1.0), 1.0)
        turn = min(max(omega / self.omega_full_rad_s, -1.0), 1.0)
        return Joystick(t_s, fwd, turn)

    def act(self, t_s: float, true_pose: Pose2D, true_speed: float) -> Joystick:
        """The stick the joystick reads this tick: the intent seen through the impairments."""
        want = self.intent(t_s, true_pose, true_speed)
        self.last_intent = want
        if not self._impairments:
            return want  # already within [-1, 1]; (0, 0) once arrived
        stick = np.array([want.forward, want.turn])
        for _, imp in self._impairments:
            stick = imp.apply(t_s, stick)
        if self.arrived or self.blocked:  # there, or given up: the user lets go of the stick
            return Joystick(t_s, 0.0, 0.0)
        f, t = stick.tolist()
        return Joystick(t_s, min(max(f, -1.0), 1.0), min(max(t, -1.0), 1.0))

    def info(self) -> dict[str, bool]:
        """Which impairments acted at the last tick (``user/<name>``), and arrival."""
        out = {key: imp.active for key, (_, imp) in zip(self._info_keys, self._impairments, strict=True)}
        out["user/arrived"] = self.arrived
        out["user/avoiding"] = self.driver.avoiding
        out["user/blocked"] = self.driver.blocked
        return out
