"""``wheelenv/SharedControl-v0``: Sidewalk-v0, the simulated user on the stick, the classical stack inside.

Also the glue between the env and :mod:`policies`: :func:`controller_conf_for` (the ClassicalController
configured for an env: its laser mount, stick scale and sidewalk side), :data:`POLICIES` /
:func:`make_policy` (the baselines by name) and :class:`EnvController` (a Policy as a ``wheelnav sim``
controller).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from classic.config import from_mapping
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.types import Command, Frame
from policies.base import Policy
from policies.contract import ContractConf, SharedAutonomy, SharedConf, decode_action
from wheelenv.env import EnvConf, SidewalkEnv
from wheelenv.scenarios import ScenarioConf

log = logging.getLogger(__name__)

SHARED_TERMS = ("stick", "override", "residual", "intervention", "near_miss", "near_hole")
"""The shared-control reward terms added to Sidewalk-v0's (wheelenv.reward.TERMS)."""


@dataclass(frozen=True)
class SharedRewardConf:
    """Weights of the shared-control reward terms (dimensionless).

    * ``stick``: ``-w_stick`` x the squared difference between the executed command and the user's stick
      command, normalised by the full stick scale (the base env's ``follow`` compares with the intent);
    * ``override``: ``-w_override`` x α while the stick is deflected (authority taken from an active user);
    * ``residual``: ``-w_residual`` x ((Δv / Δv_max)² + (Δω / Δω_max)²);
    * ``intervention``: ``-w_intervention`` on a step where the safety shield changed the command;
    * ``near_miss``: ``-w_near_miss`` x (1 - d / ``near_miss_m``) while the true clearance d between the
      chair and an obstacle or wall is below ``near_miss_m`` (a dense signal before the rare collision;
      ground truth, for training only; 0 by default: the term is then 0 and costs nothing);
    * ``near_hole``: ``-w_near_hole`` x (1 - d / ``near_hole_m``) while the true horizontal distance d
      from a wheel or castor to a hole is below ``near_hole_m`` (the same dense signal before the rare
      hole fall, which a curb's ``curb_margin`` term already has; ground truth, training only, 0 by default).
    """

    w_stick: float = 0.05
    w_override: float = 0.05
    w_residual: float = 0.02
    w_intervention: float = 0.1
    w_near_miss: float = 0.0
    near_miss_m: float = 0.15
    """Clearance (m) below which the near-miss term acts."""
    w_near_hole: float = 0.0
    near_hole_m: float = 0.3
    """Wheel-to-hole distance (m) below which the near-hole term acts."""

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not value >= 0.0:
                raise ConfigError(f"SharedRewardConf.{name} must be >= 0, got {value!r}")
        for name in ("near_miss_m", "near_hole_m"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"SharedRewardConf.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class SharedControlConf:
    """SharedControl-v0's settings: the base env, the shared-control core, the extra reward terms."""

    env: EnvConf = field(default_factory=EnvConf)
    shared: SharedConf = field(default_factory=SharedConf)
    reward: SharedRewardConf = field(default_factory=SharedRewardConf)


def _proximity(weight: float, within_m: float, distance) -> float:
    """A proximity term: -weight x (1 - d / within_m) for the true distance d = ``distance(within_m)`` (m,
    capped at within_m); 0 without asking for d when the weight is 0."""
    return -weight * (1.0 - distance(within_m) / within_m) if weight > 0.0 else 0.0


# ------------------------------------------------------------------------------------------ glue
def controller_conf_for(env: SidewalkEnv, base: ControllerConf | None = None) -> ControllerConf:
    """``base`` (default ControllerConf()) fitted to ``env``: the simulated laser's mount and the chair's
    half-width, the stick's full scale, and the path (the route itself when the scenario's route is the
    sidewalk centreline, else the §2.17 transposition with the scenario's side and offset), and the
    scenario's own settings (``ScenarioConf.controller``: the thesis' R per test, wall following)."""
    c = env.conf
    scen: ScenarioConf = env.scenario_conf
    base = scen.controller_settings(base or ControllerConf())
    geom = c.laser.scanner_geometry(c.reward.chair_half_width_m)
    arbiter = dataclasses.replace(
        base.arbiter, v_full_m_s=c.stick_v_full_m_s, omega_full_rad_s=c.stick_omega_full_rad_s
    )
    if scen.side == "center":
        return dataclasses.replace(base, scanner=geom, arbiter=arbiter, path="route")
    plan = dataclasses.replace(base.plan, side=scen.side, offset_m=scen.offset_m)
    return dataclasses.replace(base, scanner=geom, arbiter=arbiter, path="plan", plan=plan)


def contract_conf_for(env: SidewalkEnv, base: ContractConf | None = None) -> ContractConf:
    """``base`` with the env's stick scale and chair limits."""
    base = base or ContractConf()
    c, ch = env.conf, env.conf.chair
    return dataclasses.replace(
        base,
        v_full_m_s=c.stick_v_full_m_s,
        omega_full_rad_s=c.stick_omega_full_rad_s,
        v_max_m_s=ch.max_speed_m_s,
        v_reverse_max_m_s=ch.max_reverse_m_s,
        omega_max_rad_s=ch.max_omega_rad_s,
        obstacle_range_m=c.laser.max_range_m,
    )


def shared_conf_for(env: SidewalkEnv, base: SharedConf | None = None) -> SharedConf:
    base = base or SharedConf()
    return dataclasses.replace(
        base, controller=controller_conf_for(env, base.controller), contract=contract_conf_for(env, base.contract)
    )


def _manual(env):
    from policies.manual import ManualPolicy

    return ManualPolicy(env.conf.stick_v_full_m_s, env.conf.stick_omega_full_rad_s)


def _classical(env, mode="semi_autonomous"):
    from policies.classical import ClassicalPolicy

    return ClassicalPolicy(controller_conf_for(env), mode=mode)


def _autonomous(env):
    return _classical(env, "autonomous")


def _autonomous_landmark(env, slip: bool = False):
    """``autonomous`` with the detected sidewalk edges fused (the scenario's ``sidewalk_landmark`` settings
    otherwise, their width learned at the start unless surveyed there); ``slip``: with the chair's
    odometry slip model in the localiser as well."""
    from policies.classical import ClassicalPolicy

    conf = controller_conf_for(env)
    landmark = dataclasses.replace(conf.sidewalk_landmark, enabled=True)
    conf = dataclasses.replace(conf, sidewalk_landmark=landmark)
    return ClassicalPolicy(with_slip_model(conf) if slip else conf, mode="autonomous")


def _autonomous_slip(env):
    from policies.classical import ClassicalPolicy

    return ClassicalPolicy(with_slip_model(controller_conf_for(env)), mode="autonomous")


def with_slip_model(conf: ControllerConf) -> ControllerConf:
    """``conf`` with the simulated chair's odometry slip (:data:`wheelenv.chair.ODOMETRY_SLIP`) in its
    localiser."""
    from wheelenv.chair import ODOMETRY_SLIP

    return dataclasses.replace(conf, localizer=dataclasses.replace(conf.localizer, slip=ODOMETRY_SLIP))


def _blend(env, arbitration="fixed"):
    from policies.blend import BlendPolicy

    policy = BlendPolicy(0.5, arbitration, conf=shared_conf_for(env))
    if arbitration != "fixed":
        policy.name = f"blend-{arbitration}"
    return policy


def _brake(env):
    from policies.braking import BrakingModel
    from policies.residual import ResidualPolicy

    conf = shared_conf_for(env)
    policy = ResidualPolicy(BrakingModel(contract=conf.contract), conf)
    policy.name = "brake"
    return policy


def _imitate(env, name="imitate-noshield", contract: dict | None = None):
    """policies.imitation's residual, shield off (its contract bounds overridden by ``contract``)."""
    from policies.imitation import ImitationModel
    from policies.residual import ResidualPolicy

    conf = shared_conf_for(env)
    conf = dataclasses.replace(conf, shield=False, contract=dataclasses.replace(conf.contract, **(contract or {})))
    policy = ResidualPolicy(ImitationModel(contract=conf.contract), conf)
    policy.name = name
    return policy


POLICIES: dict[str, tuple[Any, str]] = {
    "manual": (_manual, "the user's stick passes through (1.0 m/s, 1.0 rad/s at full stick), no reflexes"),
    "classical": (
        _classical,
        "ClassicalController, semi-autonomous: stick overrides, navigator otherwise, reflexes on",
    ),
    "autonomous": (_autonomous, "ClassicalController, autonomous: NavPointToPoint alone (thesis test 3)"),
    "autonomous-landmark": (
        _autonomous_landmark,
        "autonomous with the detected sidewalk edges fused as lateral position measurements "
        "(classic.localization.sidewalk_landmark)",
    ),
    "autonomous-slip": (
        _autonomous_slip,
        "autonomous with the chair's odometry slip in turns on the spot in the localiser "
        "(wheelenv.chair.ODOMETRY_SLIP, classic.localization.ekf.SlipModel)",
    ),
    "autonomous-landmark-slip": (
        lambda env: _autonomous_landmark(env, slip=True),
        "autonomous-landmark with the chair's odometry slip in the localiser",
    ),
    "blend": (_blend, "fixed linear blend α = 0.5 of stick and navigator (Dragan & Srinivasa 2013), shield on"),
    "brake": (
        _brake,
        "classical plus a hand-written residual: 0.3 m/s slower within 2 m of a detected "
        "hazard or 0.3 m of a curb (policies.braking), shield on",
    ),
    "imitate-noshield": (
        _imitate,
        "the contract's action nearest to the classical command, shield off "
        "(policies.imitation: the most a residual learns by copying the stack)",
    ),
}
"""Baseline policies by name: factory(env) -> Policy, one-line help."""


def make_policy(name: str, env: SidewalkEnv) -> Policy:
    """The named baseline policy, configured for ``env``."""
    if name not in POLICIES:
        raise ConfigError(f"unknown controller {name!r}; choose from {', '.join(POLICIES)}")
    return POLICIES[name][0](env)


class EnvController:
    """A Policy driving a SidewalkEnv as a ``wheelnav sim`` controller (``command(frame) -> Command``).

    It resets the policy at the first frame of every episode (the env's route and start pose; with
    ``start_known`` False, the route only: §B.3 step 2, the classical stack takes its start from GPS).
    """

    def __init__(self, policy: Policy, env: SidewalkEnv):
        self.policy, self.env = policy, env
        self.start_known = True
        """False: the policy is reset without the start pose (ClassicalPolicy: placed from the first fix)."""
        self._episode = None
        self._last_t = None

    def command(self, frame: Frame) -> Command:
        key = (self.env.episode_seed, id(self.env.scenario))
        if key != self._episode or self._last_t is None or frame.t_s <= self._last_t:
            self.policy.reset(self.env.route, self.env.start_pose if self.start_known else None, frame.t_s)
            self._episode = key
        self._last_t = frame.t_s
        return self.policy.step(frame)


def sim_controller(name: str):
    """A ``wheelnav sim`` controller factory (env -> EnvController) for the named policy."""
    return lambda env: EnvController(make_policy(name, env), env)


def sim_classical(env):
    return sim_controller("classical")(env)


def sim_autonomous(env):
    return sim_controller("autonomous")(env)


def sim_blend(env):
    return sim_controller("blend")(env)


# ------------------------------------------------------------------------------------------ the env
def _make(kwargs: dict) -> SharedControlEnv:
    return SharedControlEnv(**kwargs)


class SharedControlEnv(gym.Env):
    """Shared control of the wheelchair: the agent blends the user's stick with the classical autonomy.

    ## Description
    :class:`wheelenv.env.SidewalkEnv` (Sidewalk-v0: same scenarios, users, sensors, physics and
    episode ends) with the simulated user on the joystick and the ClassicalController
    (``classic.controller``, semi-autonomous mode) running inside on every 10 Hz frame. The agent decides
    how much authority the autonomy gets and adds a bounded correction (``policies.contract``).

    ## Action Space
    ``Box(-1, 1, (3,), float32)``: α = (a0 + 1) / 2 toward the autonomy, Δv = a1 x ``dv_max_m_s``
    (0.3 m/s), Δω = a2 x ``domega_max_rad_s`` (0.5 rad/s); executed = clip((1 - α) user + α autonomy +
    (Δv, Δω), the chair's limits), then (``shield``, default on) the classical near-obstacle and curb
    reflexes (:func:`classic.arbitration.arbiter.arbitrate`) on top.

    ## Observation Space
    ``Box(-1, 1, (N,), float32)``, :data:`policies.contract.OBS_FIELDS`: the stick, the navigator's and
    the classical arbitration's commands, the estimate's cross-track and heading error to the planned
    path and the localiser's σ, the navigator's target point, MRDD/MRDG, detected obstacles by sector,
    odometry, the previous action, reflex flags, GPS age, progress. The classical stack's honest outputs
    only: no ground truth, no user goal.

    ## Rewards
    Sidewalk-v0's named terms (``wheelenv.reward``) plus :data:`SHARED_TERMS` (:class:`SharedRewardConf`):
    all in ``info["reward_terms"]``, the reward is their sum. Safety cost in ``info["cost"]`` (the base
    env's: falls, collisions, overhanging a drop).

    ## Starting State, Episode End
    As Sidewalk-v0.

    ## Arguments
    ``scenario``, ``user``, ``render_mode`` as Sidewalk-v0; ``conf``: a :class:`SharedControlConf` (or a
    mapping of it). ``shield``: shortcut for ``conf.shared.shield``.
    """

    metadata: ClassVar[dict[str, Any]] = SidewalkEnv.metadata

    def __init__(
        self,
        scenario: str | ScenarioConf = "city",
        user: str | None = None,
        render_mode: str | None = None,
        conf: SharedControlConf | dict | None = None,
        shield: bool | None = None,
    ):
        if isinstance(conf, dict):
            conf = from_mapping(SharedControlConf, conf)
        conf = conf or SharedControlConf()
        if shield is not None:
            conf = dataclasses.replace(conf, shared=dataclasses.replace(conf.shared, shield=bool(shield)))
        self.conf = conf
        self._init_kwargs = {"scenario": scenario, "user": user, "render_mode": render_mode, "conf": conf}
        self.base = SidewalkEnv(scenario, user, render_mode=render_mode, conf=conf.env)
        self.render_mode = render_mode
        self.core = SharedAutonomy(shared_conf_for(self.base, conf.shared))
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        b = self.core.builder
        self.observation_space = spaces.Box(b.low, b.high, dtype=np.float32)

    @property
    def frame(self) -> Frame | None:
        return self.base.frame

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        _, info = self.base.reset(seed=seed, options=options)
        b = self.base
        self.core.reset(b.route, b.start_pose, b.t_s)
        obs = self.core.observe(b.frame)
        info.update(self._shared_info())
        return obs, info

    def step(self, action):
        core, rc = self.core, self.conf.reward
        cmd = core.command(action)
        blend = core.last_blend
        user = core.user
        stick_on = core.frame.joystick is not None and not core.frame.joystick.is_neutral(core.conf.contract.deadband)
        _, _, terminated, truncated, info = self.base.step_command(cmd, core.ctl.estimate)
        cc = core.conf.contract
        ev, ew = info["command_v_m_s"], info["command_omega_rad_s"]
        dv, dw = (ev - user.v_m_s) / cc.v_full_m_s, (ew - user.omega_rad_s) / cc.omega_full_rad_s
        rv, rw = blend.dv_m_s / cc.dv_max_m_s, blend.domega_rad_s / cc.domega_max_rad_s
        terms = dict(info["reward_terms"])
        terms["stick"] = -rc.w_stick * (dv * dv + dw * dw)
        terms["override"] = -rc.w_override * blend.alpha if stick_on else 0.0
        terms["residual"] = -rc.w_residual * (rv * rv + rw * rw)
        terms["intervention"] = -rc.w_intervention if core.shield_active else 0.0
        terms["near_miss"] = _proximity(rc.w_near_miss, rc.near_miss_m, self.base.obstacle_clearance_m)
        terms["near_hole"] = _proximity(rc.w_near_hole, rc.near_hole_m, self.base.hole_clearance_m)
        info["reward_terms"] = terms
        info["executed_v_m_s"], info["executed_omega_rad_s"] = cmd.v_m_s, cmd.omega_rad_s
        info.update(self._shared_info())
        obs = core.observe(self.base.frame)
        return obs, float(sum(terms.values())), terminated, truncated, info

    def _shared_info(self) -> dict[str, Any]:
        core = self.core
        d = core.last_decision
        blend = core.last_blend
        return {
            "alpha": blend.alpha,
            "residual": (blend.dv_m_s, blend.domega_rad_s),
            "shield_active": core.shield_active,
            "shield_reason": d.reasons if d is not None else (),
            "user_v_m_s": core.user.v_m_s,
            "user_omega_rad_s": core.user.omega_rad_s,
            "autonomy_v_m_s": core.ctl.autonomy_command.v_m_s,
            "autonomy_omega_rad_s": core.ctl.autonomy_command.omega_rad_s,
            "classical_active": core.ctl.active,
        }

    def decode(self, action):
        """The (α, Δv, Δω) of an action."""
        return decode_action(action, self.core.conf.contract)

    def render(self):
        return self.base.render()

    def __reduce__(self):
        return (_make, (dict(self._init_kwargs),))

    def close(self) -> None:
        self.base.close()
