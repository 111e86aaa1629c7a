"""Simulated wheelchair users: a private goal, a pure-pursuit intent, seeded impairments, presets.

``SimulatedUser(conf, rng).reset(path_xy, goal, t_s)`` then ``.act(t_s, true_pose, true_speed)`` once
per control tick returns the :class:`classic.types.Joystick` the chair reads; ``.intent(...)`` /
``.last_intent`` is the unimpaired command: the route intent driven round the hazards the user has
noticed (``perception``: what they see of the true world; ``driver``: how they drive among it). See
``presets`` for the named users, ``sample_user`` and ``users_from_file``.
"""

from wheelenv.users.driver import DriverConf
from wheelenv.users.impairments import (
    DriftConf,
    DropoutConf,
    InattentionConf,
    LagConf,
    LaggyPilotConf,
    MisjudgeConf,
    NoisyPilotConf,
    SpasmConf,
    TremorConf,
)
from wheelenv.users.intent import Goal, IntentConf, sample_goal
from wheelenv.users.perception import LowVisionConf, PerceptionConf
from wheelenv.users.presets import (
    COMBOS,
    PARAM_RANGES,
    PRESETS,
    preset,
    sample_user,
    user_entry,
    user_params,
    users_from_file,
)
from wheelenv.users.user import SimulatedUser, UserConf

__all__ = [
    "COMBOS",
    "PARAM_RANGES",
    "PRESETS",
    "DriftConf",
    "DriverConf",
    "DropoutConf",
    "Goal",
    "InattentionConf",
    "IntentConf",
    "LagConf",
    "LaggyPilotConf",
    "LowVisionConf",
    "MisjudgeConf",
    "NoisyPilotConf",
    "PerceptionConf",
    "SimulatedUser",
    "SpasmConf",
    "TremorConf",
    "UserConf",
    "preset",
    "sample_goal",
    "sample_user",
    "user_entry",
    "user_params",
    "users_from_file",
]
