"""The blend/residual contract of shared control: action -> executed command, and the observation vector.

Action (``Box(-1, 1, (3,), float32)``, :data:`ACTION_NAMES`)::

    alpha  = (a[0] + 1) / 2                 blend weight toward the autonomy, in [0, 1]
    dv     = a[1] * dv_max_m_s              residual on the linear speed (m/s)
    domega = a[2] * domega_max_rad_s        residual on the yaw rate (rad/s)
    executed = clip((1 - alpha) * user + alpha * autonomy + (dv, domega), chair limits)

``user`` is the stick scaled like the users module documents (full stick = ``v_full_m_s`` and
``omega_full_rad_s``, 1.0 m/s and 1.0 rad/s; released stick inside the deadband = 0); ``autonomy`` is the
classical stack's navigator command (:attr:`classic.controller.ClassicalController.autonomy_command`).
With the safety shield on, the classical near-obstacle and curb reflexes are applied on top of the
executed command by :func:`classic.arbitration.arbiter.arbitrate` itself (:func:`shield`): never a second copy.

Observation (``Box(-1, 1, (N,), float32)``, :data:`OBS_FIELDS`): only what the classical stack honestly
knows at the tick (the stick, its commands, the localiser's pose error to the planned path and its
covariance, curb margins, detected obstacles by sector, odometry, the previous action); no ground truth,
no user goal. Each value is divided by its scale and clipped to [-1, 1].

:class:`SharedAutonomy` runs the ClassicalController and applies the contract; ``wheelenv``'s
SharedControl-v0 env and :class:`policies.blend.BlendPolicy` both use it, so training, evaluation and the
real chair execute the same code.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from classic.arbitration.arbiter import Decision, arbitrate, hazards_of, joystick_command
from classic.arbitration.conf import ArbiterConf
from classic.controller import ClassicalController
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.navigation.route import Route
from classic.types import Command, Frame, HazardSet, Joystick, Pose2D, wrap_angle

ACTION_NAMES = ("alpha", "dv", "domega")

SECTORS = 7
"""Obstacle sectors over the laser's 180° (SICK order: sector 0 on the right)."""


@dataclass(frozen=True)
class ContractConf:
    """Bounds of the action and scales of the observation (SI units)."""

    dv_max_m_s: float = 0.3
    """Largest residual on the linear speed."""
    domega_max_rad_s: float = 0.5
    """Largest residual on the yaw rate."""
    v_full_m_s: float = 1.0
    """Speed full forward stick means (wheelenv.users default)."""
    omega_full_rad_s: float = 1.0
    deadband: float = 0.05
    """Stick deflection at or below which the user command is 0 (as classic.arbitration.arbiter)."""
    v_max_m_s: float = 1.7
    """Chair limits the executed command is clipped to (wheelenv.chair.ChairConf defaults)."""
    v_reverse_max_m_s: float = 0.6
    omega_max_rad_s: float = 1.5
    cross_track_scale_m: float = 2.0
    sigma_scale_m: float = 2.0
    sigma_theta_scale_rad: float = 0.5
    target_scale_m: float = 5.0
    margin_scale_m: float = 2.0
    obstacle_range_m: float = 8.0
    gps_age_scale_s: float = 10.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name != "deadband" and not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"ContractConf.{name} must be a positive number, got {value!r}")
        if not 0.0 <= self.deadband < 1.0:
            raise ConfigError(f"ContractConf.deadband must be in [0, 1), got {self.deadband!r}")


class Blend(NamedTuple):
    """A decoded action: blend weight (0..1), residual (m/s, rad/s)."""

    alpha: float
    dv_m_s: float
    domega_rad_s: float


def decode_action(action, conf: ContractConf) -> Blend:
    """The blend weight and residual of a normalised action in [-1, 1]^3 (values outside are clipped)."""
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"shared-control action must be 3 finite numbers, got {action!r}")
    a = np.clip(a, -1.0, 1.0)
    return Blend(0.5 * (float(a[0]) + 1.0), float(a[1]) * conf.dv_max_m_s, float(a[2]) * conf.domega_max_rad_s)


def encode_action(alpha: float, dv_m_s: float, domega_rad_s: float, conf: ContractConf) -> np.ndarray:
    """The normalised action (float32) of a blend weight and residual (the inverse of decode_action)."""
    if not 0.0 <= alpha <= 1.0:
        raise ConfigError(f"alpha must be in [0, 1], got {alpha!r}")
    if abs(dv_m_s) > conf.dv_max_m_s or abs(domega_rad_s) > conf.domega_max_rad_s:
        raise ConfigError("residual beyond the contract's bounds")
    return np.array([2.0 * alpha - 1.0, dv_m_s / conf.dv_max_m_s, domega_rad_s / conf.domega_max_rad_s], np.float32)


@functools.lru_cache(maxsize=8)
def _stick_conf(conf: ContractConf) -> ArbiterConf:
    return ArbiterConf(deadband=conf.deadband, v_full_m_s=conf.v_full_m_s, omega_full_rad_s=conf.omega_full_rad_s)


def user_command(joystick: Joystick | None, conf: ContractConf) -> Command:
    """The stick as a command (full stick = v_full, ω_full, each axis clipped to [-1, 1]); released or
    unreadable = stop. The same scaling as :func:`classic.arbitration.arbiter.joystick_command`."""
    cmd = joystick_command(joystick, _stick_conf(conf))
    return Command(cmd.v_m_s, cmd.omega_rad_s, "user") if cmd is not None else Command.stop("user")


def blended(blend: Blend, user: Command, autonomy: Command) -> tuple[float, float]:
    """(v m/s, ω rad/s) = (1 - α) user + α autonomy + residual, before the chair's limits."""
    a = blend.alpha
    v = (1.0 - a) * user.v_m_s + a * autonomy.v_m_s + blend.dv_m_s
    w = (1.0 - a) * user.omega_rad_s + a * autonomy.omega_rad_s + blend.domega_rad_s
    return v, w


def blend_command(blend: Blend, user: Command, autonomy: Command, conf: ContractConf) -> Command:
    """executed = (1 - α) user + α autonomy + residual, clipped to the chair's limits."""
    v, w = blended(blend, user, autonomy)
    v = min(max(v, -conf.v_reverse_max_m_s), conf.v_max_m_s)
    w = min(max(w, -conf.omega_max_rad_s), conf.omega_max_rad_s)
    return Command(float(v), float(w), "blend")


def shield(ctl: ClassicalController, frame: Frame, command: Command, drops=None) -> Decision:
    """The classical reflexes (estop, no laser, near obstacle, curb margins, hard limits) on ``command``.

    :func:`classic.arbitration.arbiter.arbitrate` in the semi-autonomous mode with no stick and ``command`` as the
    navigator's: exactly what the classical stack would do to its own navigator command this tick,
    with the controller's current curb observation, remembered drops (``drops``: those already
    computed for this tick, else asked of the controller) and this tick's remembered raised obstacles
    (``ctl.guard_hazards``).
    """
    c = ctl.conf
    laser_ok = ctl.decision is None or ctl.decision.active != "no_laser"
    if drops is None:  # the same hazards the controller's step() gives its own arbitration
        drops = ctl.drop_hazards(ahead_only=False)
    return arbitrate(
        "semi_autonomous",
        None,
        command,
        ctl.curb,
        c.arbiter,
        c.curb,
        c.scanner,
        estop=frame.estop,
        extra_hazards=drops,
        guard_hazards=ctl.guard_hazards,
        laser_ok=laser_ok,
        beside_seen=ctl.beside_seen,
    )


# ------------------------------------------------------------------------------------------ observation
def _obs_fields() -> tuple[tuple[str, str], ...]:
    f = [
        ("stick_forward", "user's stick, forward axis [-1, 1]"),
        ("stick_turn", "user's stick, turn axis [-1, 1] (+ left)"),
        ("autonomy_v", "navigator command v / v_full"),
        ("autonomy_omega", "navigator command ω / ω_full"),
        ("classical_v", "classical arbitration's command v / v_full (semi-autonomous, reflexes)"),
        ("classical_omega", "classical arbitration's command ω / ω_full"),
        ("cross_track", "estimate's signed distance to the planned path (+ left) / cross_track_scale_m"),
        ("heading_error", "estimate's heading minus the path's, / π"),
        ("sigma_cross", "localiser σ across the path / sigma_scale_m"),
        ("sigma_along", "localiser σ along the path / sigma_scale_m"),
        ("sigma_theta", "localiser σ of the heading / sigma_theta_scale_rad"),
        ("target_x", "navigator's target point, body x / target_scale_m"),
        ("target_y", "navigator's target point, body y / target_scale_m"),
        ("mrdd", "right curb margin MRDD / margin_scale_m (1 when unknown)"),
        ("mrdd_known", "1 when Den1 is measured, else 0"),
        ("mrdg", "left curb margin MRDG / margin_scale_m (1 when unknown)"),
        ("mrdg_known", "1 when Den2 is measured, else 0"),
    ]
    f += [(f"positive_{k}", f"nearest raised obstacle in sector {k} / obstacle_range_m") for k in range(SECTORS)]
    f += [(f"negative_{k}", f"nearest drop/hole in sector {k} / obstacle_range_m") for k in range(SECTORS)]
    f += [
        ("odom_v", "encoder speed / v_max_m_s"),
        ("odom_omega", "encoder yaw rate / omega_max_rad_s"),
        ("prev_alpha", "previous action[0]"),
        ("prev_dv", "previous action[1]"),
        ("prev_domega", "previous action[2]"),
        ("reflex_obstacle", "1 when the classical obstacle reflex decided the last tick"),
        ("reflex_curb", "1 when the classical curb reflex decided the last tick"),
        ("no_laser", "1 when the scan is missing or stale"),
        ("gps_age", "age of the latest fix / gps_age_scale_s (1 with none)"),
        ("progress", "fraction of the planned path behind the chair's estimate"),
    ]
    return tuple(f)


OBS_FIELDS: tuple[tuple[str, str], ...] = _obs_fields()
"""(name, meaning) of every observation entry, in order."""
OBS_NAMES = tuple(name for name, _ in OBS_FIELDS)
OBS_INDEX: dict[str, int] = {name: k for k, name in enumerate(OBS_NAMES)}
"""Position of each named entry in the observation vector."""
OBS_SIZE = len(OBS_FIELDS)


def observed_commands(obs: np.ndarray, conf: ContractConf) -> tuple[Command, Command]:
    """The user's command (the stick as :func:`user_command` scales it) and the autonomy's, as the
    observation holds them (m/s, rad/s)."""
    i = OBS_INDEX
    user = user_command(Joystick(0.0, float(obs[i["stick_forward"]]), float(obs[i["stick_turn"]])), conf)
    autonomy = Command(
        float(obs[i["autonomy_v"]]) * conf.v_full_m_s,
        float(obs[i["autonomy_omega"]]) * conf.omega_full_rad_s,
        "autonomy",
    )
    return user, autonomy


def nearest_action(obs: np.ndarray, conf: ContractConf, prefer_alpha: float) -> np.ndarray:
    """The action (float32 (3,)) whose executed command comes nearest to the observation's classical
    command (``classical_v``, ``classical_omega``) within the residual bounds.

    Two blend weights are tried, each with the residual that closes the rest, clipped to the bounds:
    ``prefer_alpha`` (the base arbitration's), then the α in [0, 1] that brings ``(1 - α) user + α
    autonomy`` nearest to the classical command (least squares over v and ω). The nearer wins; a tie
    keeps ``prefer_alpha``, so under wide bounds the action is a smooth function of the observation (the
    least-squares α alone jumps between 0 and 1 as the two commands turn).
    """
    scale = np.array([conf.v_full_m_s, conf.omega_full_rad_s])
    bound = np.array([conf.dv_max_m_s, conf.domega_max_rad_s])
    i = OBS_INDEX
    u, au = observed_commands(obs, conf)
    user = np.array([u.v_m_s, u.omega_rad_s])
    auto = np.array([au.v_m_s, au.omega_rad_s])
    target = np.array([obs[i["classical_v"]], obs[i["classical_omega"]]], float) * scale
    gap = auto - user
    den = float(gap @ gap)
    ls_alpha = 0.0 if den < 1e-12 else min(max(float((target - user) @ gap) / den, 0.0), 1.0)
    best = None
    for alpha in (float(prefer_alpha), ls_alpha):
        need = target - ((1.0 - alpha) * user + alpha * auto)
        rest = np.clip(need, -bound, bound)
        miss = float(np.sum((need - rest) ** 2))
        if best is None or miss < best[0] - 1e-12:
            best = (miss, alpha, rest)
    _, alpha, rest = best
    return np.array([2.0 * alpha - 1.0, rest[0] / bound[0], rest[1] / bound[1]], np.float32)


def executed_command(obs: np.ndarray, action: np.ndarray, conf: ContractConf) -> tuple[float, float]:
    """(v m/s, ω rad/s) that ``action`` executes on ``obs``, before the chair's limits: (1 - α) x the
    stick's command + α x the autonomy's + the residual (:func:`blended`)."""
    return blended(decode_action(action, conf), *observed_commands(obs, conf))


def executed_v(obs: np.ndarray, action: np.ndarray, conf: ContractConf) -> float:
    """The linear speed (m/s) of :func:`executed_command`."""
    return executed_command(obs, action, conf)[0]


def executed_omega(obs: np.ndarray, action: np.ndarray, conf: ContractConf) -> float:
    """The yaw rate (rad/s) of :func:`executed_command`."""
    return executed_command(obs, action, conf)[1]


def _residual_into(action: np.ndarray, k: int, value: float, lo: float, hi: float, bound: float) -> np.ndarray:
    """``action`` with its residual component ``k`` (1: Δv, 2: Δω; normalised by ``bound``) moved as
    little as the bounds allow so that the executed ``value`` it gives comes into [lo, hi]."""
    capped = min(max(value, lo), hi)
    if capped == value:
        return np.asarray(action, np.float32)
    out = np.array(action, np.float32)
    out[k] = np.clip(float(out[k]) + (capped - value) / bound, -1.0, 1.0)
    return out


def cap_speed(obs: np.ndarray, action: np.ndarray, reference: np.ndarray, conf: ContractConf) -> np.ndarray:
    """``action`` (float32 (3,)) with its Δv changed as little as the bounds allow so that its executed
    speed lies between 0 and the ``reference`` action's: it may slow the chair or steer it, never move
    it where the reference stands still, the other way, or faster than the reference drives."""
    v, v_ref = executed_v(obs, action, conf), executed_v(obs, reference, conf)
    return _residual_into(action, 1, v, min(0.0, v_ref), max(0.0, v_ref), conf.dv_max_m_s)


def cap_turn(obs: np.ndarray, action: np.ndarray, reference: np.ndarray, conf: ContractConf) -> np.ndarray:
    """``action`` (float32 (3,)) with its Δω changed as little as the bounds allow so that its executed
    yaw rate lies between the user's (the stick's, :func:`observed_commands`) and the ``reference``
    action's: it may turn the chair as the user asks, as the reference does, or in between, never a turn
    that neither of them asked for (rad/s)."""
    user, autonomy = observed_commands(obs, conf)
    w = blended(decode_action(action, conf), user, autonomy)[1]
    w_ref = blended(decode_action(reference, conf), user, autonomy)[1]
    return _residual_into(
        action, 2, w, min(user.omega_rad_s, w_ref), max(user.omega_rad_s, w_ref), conf.domega_max_rad_s
    )


class _PathProjector:
    """Signed cross-track, along-track station and segment heading of a point on a polyline (vectorised)."""

    def __init__(self, points: np.ndarray):
        self.points = points
        pts = np.asarray(points, dtype=float)
        if len(pts) < 2:
            pts = np.vstack([pts, pts + np.array([1e-6, 0.0])])
        self.a = pts[:-1]
        d = np.diff(pts, axis=0)
        self.len = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        self.u = d / self.len[:, None]
        self.s0 = np.concatenate([[0.0], np.cumsum(self.len)])
        self.total = float(self.s0[-1])

    def project(self, x: float, y: float) -> tuple[float, float, float]:
        """(signed lateral + left m, station s m, heading of the segment rad)."""
        rx, ry = x - self.a[:, 0], y - self.a[:, 1]
        t = np.clip(rx * self.u[:, 0] + ry * self.u[:, 1], 0.0, self.len)
        ex, ey = rx - t * self.u[:, 0], ry - t * self.u[:, 1]
        k = int(np.argmin(ex * ex + ey * ey))
        cross = self.u[k, 0] * ey[k] - self.u[k, 1] * ex[k]
        lat = math.hypot(ex[k], ey[k])
        heading = math.atan2(self.u[k, 1], self.u[k, 0])
        return (lat if cross >= 0.0 else -lat), float(self.s0[k] + t[k]), heading


class ObservationBuilder:
    """Builds the flat, normalised observation of :data:`OBS_FIELDS` from the controller's state."""

    def __init__(self, conf: ContractConf | None = None):
        self.conf = conf or ContractConf()
        self._proj: _PathProjector | None = None

    @property
    def low(self) -> np.ndarray:
        return np.full(OBS_SIZE, -1.0, np.float32)

    @property
    def high(self) -> np.ndarray:
        return np.full(OBS_SIZE, 1.0, np.float32)

    def reset(self) -> None:
        self._proj = None

    def build(
        self, frame: Frame, ctl: ClassicalController, classical: Command, prev_action: np.ndarray, drops=None
    ) -> np.ndarray:
        """The observation after ``ctl.step(frame)`` returned ``classical`` (``drops``: the controller's
        remembered drop hazards for this tick, if already computed)."""
        c = self.conf
        out = np.zeros(OBS_SIZE, np.float64)
        j = frame.joystick
        fwd, turn = (j.forward, j.turn) if j is not None else (0.0, 0.0)
        out[0], out[1] = (fwd if math.isfinite(fwd) else 0.0), (turn if math.isfinite(turn) else 0.0)
        auto = ctl.autonomy_command
        out[2], out[3] = auto.v_m_s / c.v_full_m_s, auto.omega_rad_s / c.omega_full_rad_s
        out[4], out[5] = classical.v_m_s / c.v_full_m_s, classical.omega_rad_s / c.omega_full_rad_s
        pose = ctl.pose
        pts = ctl.navigation.nav.points
        if self._proj is None or self._proj.points is not pts:
            self._proj = _PathProjector(pts)
        lat, s, heading = self._proj.project(pose.x_m, pose.y_m)
        out[6] = lat / c.cross_track_scale_m
        out[7] = wrap_angle(pose.theta_rad - heading) / math.pi
        cov = np.asarray(ctl.estimate.cov, dtype=float)
        ch, sh = math.cos(heading), math.sin(heading)
        along = ch * ch * cov[0, 0] + 2 * ch * sh * cov[0, 1] + sh * sh * cov[1, 1]
        across = sh * sh * cov[0, 0] - 2 * ch * sh * cov[0, 1] + ch * ch * cov[1, 1]
        out[8] = math.sqrt(max(across, 0.0)) / c.sigma_scale_m
        out[9] = math.sqrt(max(along, 0.0)) / c.sigma_scale_m
        out[10] = math.sqrt(max(cov[2, 2], 0.0)) / c.sigma_theta_scale_rad
        tx, ty = ctl.navigation.nav.target_xy - (pose.x_m, pose.y_m)
        cth, sth = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        out[11] = (cth * tx + sth * ty) / c.target_scale_m
        out[12] = (-sth * tx + cth * ty) / c.target_scale_m
        mrdd, mrdg = ctl.margins
        out[13], out[14] = (mrdd / c.margin_scale_m, 1.0) if mrdd is not None else (1.0, 0.0)
        out[15], out[16] = (mrdg / c.margin_scale_m, 1.0) if mrdg is not None else (1.0, 0.0)
        out[17 : 17 + 2 * SECTORS] = self._sectors(ctl, drops)
        i = 17 + 2 * SECTORS
        odo = frame.odometry
        out[i], out[i + 1] = odo.v_m_s / c.v_max_m_s, odo.omega_rad_s / c.omega_max_rad_s
        out[i + 2 : i + 5] = prev_action
        active = ctl.active
        out[i + 5], out[i + 6], out[i + 7] = active == "obstacle", active == "curb", active == "no_laser"
        gps = frame.gps
        out[i + 8] = 1.0 if gps is None else (frame.t_s - gps.t_s) / c.gps_age_scale_s
        out[i + 9] = s / self._proj.total if self._proj.total > 0.0 else 0.0
        np.nan_to_num(out, copy=False, nan=0.0, posinf=1.0, neginf=-1.0)
        return np.clip(out, -1.0, 1.0).astype(np.float32)

    def _sectors(self, ctl: ClassicalController, drops=None) -> np.ndarray:
        """Nearest positive / negative non-edge obstacle per 180°/SECTORS sector, / obstacle_range_m."""
        out = np.ones(2 * SECTORS)
        if ctl.curb is None:
            return out
        drops = HazardSet.of(ctl.drop_hazards() if drops is None else drops)
        solid = (drops[int(k)] for k in np.flatnonzero(~drops.edge))  # remembered drops: edges, all skipped
        for h in itertools.chain(hazards_of(ctl.curb), solid):
            if h.edge:
                continue
            bearing = math.atan2(h.y_m, h.x_m) + 0.5 * math.pi  # SICK angle: 0 right, π left
            k = min(max(int(bearing / math.pi * SECTORS), 0), SECTORS - 1)
            k += SECTORS if h.kind == "negative" else 0
            out[k] = min(out[k], math.hypot(h.x_m, h.y_m) / self.conf.obstacle_range_m)
        return out


# ------------------------------------------------------------------------------------------ the core
@dataclass(frozen=True)
class SharedConf:
    """The shared-control core: the classical stack, the contract, the safety shield."""

    controller: ControllerConf = field(default_factory=lambda: ControllerConf(mode="semi_autonomous"))
    contract: ContractConf = field(default_factory=ContractConf)
    shield: bool = True
    """Apply the classical near-obstacle and curb reflexes on top of the executed command."""


class SharedAutonomy:
    """The ClassicalController plus the contract: ``observe(frame)`` then ``command(action)`` each tick.

    ``observe`` runs the classical stack on the frame (localisation, curbs, navigator, its own
    arbitration) and returns the observation; ``command`` turns an action into the executed command
    (blend, residual, clip, shield). After ``command``: :attr:`last_blend`, :attr:`last_decision` (the
    shield's, None when off) and :attr:`shield_active` (True when a reflex changed the command).
    """

    def __init__(self, conf: SharedConf | None = None):
        self.conf = conf or SharedConf()
        self.ctl = ClassicalController(self.conf.controller)
        self.builder = ObservationBuilder(self.conf.contract)
        self.prev_action = np.zeros(3)

    def reset(self, route: Route, start: Pose2D, t_s: float = 0.0) -> None:
        self.ctl.reset(route, start, t_s)
        self.builder.reset()
        self.prev_action = np.zeros(3)
        self.frame: Frame | None = None
        self.classical: Command = Command.stop()
        self.last_blend = Blend(0.0, 0.0, 0.0)
        self.last_decision: Decision | None = None
        self.shield_active = False
        self.user: Command = Command.stop("user")

    def observe(self, frame: Frame) -> np.ndarray:
        """Run the classical stack on ``frame``; the observation (float32, :data:`OBS_FIELDS`)."""
        self.frame = frame
        self.classical = self.ctl.step(frame)
        self.user = user_command(frame.joystick, self.conf.contract)
        # the drops the controller's own arbitration was given this tick, for the shield (all remembered
        # drops: its swept guard needs those beside and behind the chair too) and the obs (its sectors
        # skip edge hazards, which every remembered drop is)
        self._drops = self.ctl.arbiter_drops
        return self.builder.build(frame, self.ctl, self.classical, self.prev_action, self._drops)

    def command(self, action) -> Command:
        """The executed command of ``action`` for the frame last observed."""
        if self.frame is None:
            raise ConfigError("SharedAutonomy.observe(frame) must come before command(action)")
        blend = decode_action(action, self.conf.contract)
        self.prev_action = np.clip(np.asarray(action, dtype=float).reshape(3), -1.0, 1.0)
        self.last_blend = blend
        cmd = blend_command(blend, self.user, self.ctl.autonomy_command, self.conf.contract)
        self.last_decision = None
        self.shield_active = False
        if self.conf.shield:
            self.last_decision = shield(self.ctl, self.frame, cmd, self._drops)
            # a reflex (estop, no laser, obstacle, curb) decided; the hard-limit clip alone is not one
            self.shield_active = self.last_decision.active != "navigator"
            out = self.last_decision.command
            cmd = Command(out.v_m_s, out.omega_rad_s, out.source if self.shield_active else "blend")
        return cmd


__all__ = [
    "ACTION_NAMES",
    "OBS_FIELDS",
    "OBS_INDEX",
    "OBS_NAMES",
    "OBS_SIZE",
    "SECTORS",
    "Blend",
    "ContractConf",
    "ObservationBuilder",
    "SharedAutonomy",
    "SharedConf",
    "blend_command",
    "decode_action",
    "encode_action",
    "shield",
    "user_command",
]
