"""``wheelenv/Sidewalk-v0``: the powered wheelchair on a pybullet sidewalk, driven by a direct (v, ω) command.

Over 500 lines on purpose: one class, the Gymnasium env, whose reset / step / render / episode-end logic reads
best in one place (its configs are in ``wheelenv.env_conf``, the world in ``wheelenv.world``).
"""

from __future__ import annotations

import contextlib
import logging
import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pybullet as p
from gymnasium import spaces

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.types import Command, Estimate, Frame, GpsFix, Joystick, Odometry, Pose2D
from wheelenv.chair import CASTOR_LINKS, WHEEL_LINKS, Chair
from wheelenv.env_conf import EnvConf, apply_reset_options, kidnap_option
from wheelenv.goal_placement import reachable_goal
from wheelenv.kidnap import set_down_pose
from wheelenv.last_line import LastLine
from wheelenv.observation import AnchoredFrame, Observer, observation_space
from wheelenv.render import HumanViewer, camera_image
from wheelenv.reward import PathTracker, reward_terms
from wheelenv.scenarios import Scenario, ScenarioConf, load_scenario, scenario_conf
from wheelenv.sensors.gps import GpsSimulator, gps_preset
from wheelenv.sensors.laser import TiltedLaser
from wheelenv.sensors.odometry import WheelEncoders
from wheelenv.users import Goal, SimulatedUser, UserConf, preset, sample_goal, sample_user
from wheelenv.world.builder import World
from wheelenv.world.events import FallDetector, detect_collisions
from wheelenv.world.physics import configure, new_client, step_control

log = logging.getLogger(__name__)

FALL_CHECK_MARGIN_M = 0.02
"""Slack (m) of the no-fall shortcut for pybullet's link states lagging the base pose (one substep)."""
CONTACT_REACH_MARGIN_M = 0.1
"""Added (m) to the chair's bounding box for the no-collision shortcut (contact thresholds)."""

STREAMS = ("scenario", "start", "user_conf", "user", "goal", "gps", "odometry", "laser")
"""The episode's random sources, one Generator each, spawned in this order from the episode seed."""


def _make(kwargs: dict) -> SidewalkEnv:
    return SidewalkEnv(**kwargs)


def end_reason(reached: bool, fell: bool, collided: bool, blocked: bool, timed_out: bool) -> str | None:
    """Why an episode ended: goal, fall, collision, blocked (the user gave up) or timeout; None: it runs on."""
    for reason, flag in (("fall", fell), ("collision", collided), ("goal", reached), ("blocked", blocked)):
        if flag:
            return reason
    return "timeout" if timed_out else None


class SidewalkEnv(gym.Env):
    """A powered wheelchair on a city sidewalk, commanded directly in (v, ω), seeing only its sensors.

    ## Description
    The pybullet world of a scenario (``wheelenv.scenarios``: the thesis' tests or a random city walk):
    a sidewalk with curbs, walls, obstacles, holes and curb cuts. A simulated user (``wheelenv.users``)
    holds a private goal and moves the joystick toward it; the agent drives the chair. Control runs at
    10 Hz (``PhysicsConf.control_hz``), physics ``substeps`` times faster; the GPS fixes arrive at 5 Hz.
    For shared control, ``env.frame`` is the :class:`classic.types.Frame` of the last tick and
    ``step_command(Command)`` steps with a command in SI units (``step`` maps the action to it).

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: (forward, turn). v = forward x ``max_speed_m_s`` (x
    ``max_reverse_m_s`` when negative), ω = turn x ``max_omega_rad_s`` of ``ChairConf``; the chair's
    motor controller then ramps and clips it.

    ## Observation Space
    A ``Dict`` (``obs_mode="dict"``) or its flat ``Box`` concatenation (``"flat"``), float32:
    ``laser`` (181,) ranges in m [0, 8]; ``odometry`` (2,) encoder v m/s, ω rad/s; ``gps`` (5,) x_m, y_m
    of the latest fix in the ENU frame of the route's datum, valid, age_s, HDOP; ``joystick`` (2,) the
    user's stick. Honest sensor values only: ground truth is in ``info``.

    ## Rewards
    Named terms in ``info["reward_terms"]`` (``wheelenv.reward``): progress toward the user's goal,
    following the user's intent, comfort, curb margin, collision, fall, goal. The safety cost
    (falls, collisions, overhanging a drop) is ``info["cost"]``.

    ## Starting State
    At rest on the user's path ``start_s_m`` from its start, heading along it (optionally perturbed by
    ``start_lateral_m`` / ``start_heading_rad``). A generated scenario (``city``) draws a new world for
    every episode.

    ## Episode End
    Terminated when the user reaches their final goal, the chair falls (a wheel or castor more than
    ``fall_drop_m`` below the surface: off a curb or into a hole; or tilts past ``max_tilt_rad``) or
    collides with an obstacle or a wall, or the user gives up (``info["blocked"]``: the way is closed
    as far as they see). Truncated at the scenario's time limit. ``info["end_reason"]`` says which
    (goal, fall, collision, blocked, timeout; None while it runs).

    ## Arguments
    ``scenario``: a bundled name (``wheelenv.scenarios.list_scenarios()``), a ``FILE.gpx``/``FILE.yaml``
    or a ScenarioConf; ``user``: a preset name, ``train``/``heldout`` (a random user per episode from
    that pool) or None (the scenario's default); ``render_mode``: None, ``rgb_array`` or ``human``;
    ``conf``: an :class:`EnvConf` (or a mapping of it).

    ``reset(seed=, options=)``: ``options`` may hold ``chair`` (a :class:`ChairConf`, or a mapping of
    fields overriding ``conf.chair``'s: this episode's mass, wheel torque and frictions, e.g. for domain
    randomisation; the command limits of :data:`wheelenv.env_conf.CHAIR_LIMITS` must equal ``conf.chair``'s),
    ``gps_preset`` (a preset name of ``wheelenv.sensors.gps``) and ``kidnap`` (a
    :class:`wheelenv.kidnap.KidnapConf` or a mapping of it, None for none: replaces the scenario's,
    §3.7.2). They hold for that episode only
    (``episode_conf``); a reset without them returns to ``conf``. Any other key, or a bad value, raises
    ConfigError before anything is reset.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | ScenarioConf = "city",
        user: str | None = None,
        render_mode: str | None = None,
        conf: EnvConf | dict | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None, rgb_array or human, got {render_mode!r}")
        self.conf = from_mapping(EnvConf, conf) if isinstance(conf, dict) else (conf or EnvConf())
        self._init_kwargs = {"scenario": scenario, "user": user, "render_mode": render_mode, "conf": self.conf}
        self.scenario_conf = scenario if isinstance(scenario, ScenarioConf) else scenario_conf(scenario)
        self.user_spec = user if user is not None else self.scenario_conf.user
        for entry in self.user_spec if isinstance(self.user_spec, tuple | list) else (self.user_spec,):
            if not isinstance(entry, UserConf) and entry not in ("train", "heldout"):
                preset(entry)  # fail now on a bad name
        gps_preset(self.conf.gps_preset or self.scenario_conf.gps_preset)
        self.render_mode = render_mode
        c = self.conf
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = observation_space(c.laser.num_beams, c.laser.max_range_m, c.obs_mode == "flat")
        self.client_id = new_client(c.physics)
        self._fixed: Scenario | None = None
        if self.scenario_conf.route.source != "city":
            self._fixed = load_scenario(self.scenario_conf)
            _ = self._fixed.layout
        self.scenario: Scenario | None = None
        self.world: World | None = None
        self.chair: Chair | None = None
        self.frame: Frame | None = None
        self._viewer: HumanViewer | None = None
        self._closed = False
        self.episode_conf: EnvConf = self.conf
        """The EnvConf of the current episode: ``conf`` with the reset options applied."""

    # -- public views for wrappers ------------------------------------------------------------------
    def _current(self) -> Scenario:
        scen = self.scenario or self._fixed
        if scen is None:
            raise ConfigError("a generated scenario exists only after SidewalkEnv.reset()")
        return scen

    @property
    def route(self):
        """The scenario's Route (its datum is the ENU frame of everything)."""
        return self._current().route

    @property
    def path_xy(self) -> np.ndarray:
        """The sidewalk centreline (N, 2), ENU metres."""
        return self._current().path_xy

    @property
    def layout(self):
        return self._current().layout

    @property
    def start_pose(self) -> Pose2D:
        return self._start_pose

    @property
    def intent(self) -> Joystick:
        """The simulated user's unimpaired intent at the last tick (privileged: baselines, rewards)."""
        return self._intent

    @property
    def t_s(self) -> float:
        return self._steps * self.conf.physics.control_dt_s

    # -- episode ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.episode_conf = apply_reset_options(self.conf, options)
        kidnap = kidnap_option(options, None)  # checked before anything is reset
        super().reset(seed=seed)
        self.episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        rng = dict(
            zip(
                STREAMS,
                (np.random.default_rng(s) for s in np.random.SeedSequence(self.episode_seed).spawn(len(STREAMS))),
                strict=True,
            )
        )
        scen = self._fixed or load_scenario(self.scenario_conf, rng["scenario"])
        self.scenario = scen
        self.kidnap = kidnap if options and "kidnap" in options else scen.conf.kidnap
        """This episode's transport (§3.7.2, :mod:`wheelenv.kidnap`), None: none."""
        self.kidnapped_at: Pose2D | None = None
        """Where the chair was set down (None: not yet, or no kidnapping this episode)."""
        self._build_world(scen)
        c = self.episode_conf
        path = scen.user_path_xy
        heading = math.atan2(path[1, 1] - path[0, 1], path[1, 0] - path[0, 0])
        d_lat = float(rng["start"].uniform(-1.0, 1.0)) * c.start_lateral_m
        d_th = float(rng["start"].uniform(-1.0, 1.0)) * c.start_heading_rad
        x0, y0 = path[0, 0] - math.sin(heading) * d_lat, path[0, 1] + math.cos(heading) * d_lat
        self._start_pose = Pose2D(float(x0), float(y0), heading + d_th)
        self.chair.reset(x0, y0, heading + d_th, float(scen.layout.surface_z(x0, y0)))
        self._measure_chair()
        sw, cc = scen.layout.conf.sidewalk, c.chair
        self._step_consts = {  # what every step reads of the configuration, looked up once
            "half_width_m": 0.5 * sw.width_m,
            "right_edge": scen.layout.right_edge_type != "flush",
            "left_edge": scen.layout.left_edge_type != "flush",
            "full_scale": (c.stick_v_full_m_s, c.stick_omega_full_rad_s),
            "accel_limits": (cc.max_accel_m_s2, cc.max_alpha_rad_s2),
            "dt_s": c.physics.control_dt_s,
        }
        # sensors and the user, each with its own stream
        self.encoders = WheelEncoders(c.odometry, rng["odometry"])
        self.encoders.set_wheel_angles(*self.chair.wheel_angles_rad())
        gps_conf = gps_preset(c.gps_preset or scen.conf.gps_preset)
        self.gps = GpsSimulator(gps_conf, AnchoredFrame(scen.route.frame), rng["gps"])
        self.laser = TiltedLaser(self.client_id, c.laser, rng["laser"])
        spec = self.user_spec
        if isinstance(spec, tuple | list):  # a list of users: one per episode, drawn by the seed
            spec = spec[int(rng["user_conf"].integers(len(spec)))]
        if isinstance(spec, UserConf):
            self.user_conf: UserConf = spec
        else:
            self.user_conf = sample_user(rng["user_conf"], spec) if spec in ("train", "heldout") else preset(spec)
        self.user = SimulatedUser(self.user_conf, rng["user"], c.stick_v_full_m_s, c.stick_omega_full_rad_s)
        goal = (
            Goal(tuple(path[-1].tolist()))
            if scen.conf.goal == "end" or scen.return_path_xy is not None
            else sample_goal(rng["goal"], path)
        )
        self.user.reset(path, reachable_goal(goal, scen.layout), 0.0, scen.layout)
        self._leg_path = PathTracker(path)
        self._leg = 0
        self.observer = Observer(self.gps.frame, c.laser.num_beams, c.laser.max_range_m, c.obs_mode == "flat")
        self._tracker = PathTracker(scen.path_xy, scen.layout.closed)
        self._steps = 0
        self._fix: GpsFix | None = None
        self._gps_k = -1
        self._executed = (0.0, 0.0)
        self._time_limit_s = c.time_limit_s or scen.time_limit_s
        pose = self._read_state()
        self._true_v = (0.0, 0.0)
        station = self._tracker.reset(pose.x_m, pose.y_m)
        self._goal_ref: Goal | None = None
        self._remaining_m = self._goal_distance(pose)
        self.last_line = LastLine(c.last_line, scen.route.xy_m, scen.route.frame) if c.last_line.enabled else None
        self._estimate: Estimate | None = None
        self.frame = self._checked(self._sense(Odometry(0.0, 0.0, 0.0, c.physics.control_dt_s), pose, 0.0))
        info = self._info(pose, station, [], [], {}, 0.0, False)
        return self.observer.observe(self.frame), info

    def _build_world(self, scen: Scenario) -> None:
        """Fresh bodies every episode (resetSimulation: bit-for-bit episodes whatever came before)."""
        cid = self.client_id
        p.resetSimulation(physicsClientId=cid)
        configure(cid, self.conf.physics)
        self.world = World(cid, scen.layout, visuals=self.render_mode is not None)
        self.chair = Chair(cid, self.episode_conf.chair)
        self._fall_detector = FallDetector(scen.layout, self.conf.fall_drop_m, self.conf.max_tilt_rad)
        names = WHEEL_LINKS + CASTOR_LINKS
        self._link_ids = [self.chair.link_ids[n] for n in names]
        self._link_radii = [self.chair.wheel_radius_m] * len(WHEEL_LINKS) + [self.chair.castor_radius_m] * len(
            CASTOR_LINKS
        )

    def _measure_chair(self) -> None:
        """Constants of the chair's rigid geometry for the per-step checks (chair at rest, just reset).

        ``_link_offsets``: wheel and castor centres in the axle frame (m), with their radii;
        ``_box_centre`` / ``_box_half``: a box in the axle frame (m) that holds every link's bounding box,
        grown by ``CONTACT_REACH_MARGIN_M`` (the wheels turn about their axes, which leaves their
        cylinders in place); ``_contact_bodies``: the bodies a contact with is a collision.
        """
        cid, body = self.client_id, self.chair.body_id
        states = p.getLinkStates(body, self._link_ids, computeForwardKinematics=1, physicsClientId=cid)
        pos, rot = self.chair.pose3d()
        self._link_offsets = [
            (tuple((rot.T @ (np.array(st[0]) - pos)).tolist()), r)
            for st, r in zip(states, self._link_radii, strict=True)
        ]
        corners = []
        for link in [-1, *self.chair.link_ids.values()]:
            lo, hi = p.getAABB(body, link, physicsClientId=cid)
            corners += [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        local = (np.array(corners) - pos) @ rot  # the corners in the axle frame
        lo_b, hi_b = local.min(axis=0), local.max(axis=0)
        self._box_centre = tuple(((lo_b + hi_b) / 2).tolist())
        self._box_half = tuple(((hi_b - lo_b) / 2 + CONTACT_REACH_MARGIN_M).tolist())
        self._contact_bodies = frozenset(
            b for b, info in self.world.bodies.items() if info.kind not in ("street", "ground")
        )

    # -- stepping -----------------------------------------------------------------------------------
    def action_to_command(self, action) -> Command:
        """The (v, ω) command of a normalised action (forward, turn) in [-1, 1]."""
        if type(action) is np.ndarray and action.shape == (2,):
            fwd, turn = action.tolist()  # the usual case: no array conversion
        else:
            a = np.asarray(action, dtype=float).reshape(-1)
            if a.shape != (2,):
                raise ConfigError(f"action must be 2 finite numbers, got {action!r}")
            fwd, turn = a.tolist()
        if not (math.isfinite(fwd) and math.isfinite(turn)):
            raise ConfigError(f"action must be 2 finite numbers, got {action!r}")
        fwd, turn = min(max(float(fwd), -1.0), 1.0), min(max(float(turn), -1.0), 1.0)
        c = self.conf.chair
        v = fwd * (c.max_speed_m_s if fwd >= 0.0 else c.max_reverse_m_s)
        return Command(v, turn * c.max_omega_rad_s, "action")

    def step(self, action):
        return self.step_command(self.action_to_command(action))

    def apply_command(self, command: Command) -> tuple[float, float]:
        """Send ``command`` to the motors (once per control step), through the last line of defence
        (``conf.last_line``: the supervisor's decision on the last frame, then the final limiter) when
        it is on; returns the executed (v, ω)."""
        if self.frame is None:
            raise ConfigError("SidewalkEnv.reset() must be called before stepping")
        sent = self.last_line.limit(command) if self.last_line is not None else command
        self._executed = self.chair.command(sent.v_m_s, sent.omega_rad_s)
        return self._executed

    def _checked(self, frame: Frame) -> Frame:
        """``frame`` as the controller may see it: the supervisor's decision taken on it (an
        implausible fix withheld), as on the chair; unchanged with the last line off."""
        return self.last_line.check(frame, self._estimate) if self.last_line is not None else frame

    def tick(self) -> Frame:
        """Advance one control period of physics and read every sensor: the next Frame (``env.frame``)."""
        c = self.conf
        step_control(self.client_id, c.physics)
        self._steps += 1
        t = self.t_s
        left, right = self.chair.wheel_angles_rad()
        odo = self.encoders.from_wheel_angles(t, left, right, c.physics.control_dt_s)
        pose = self._read_state()
        self.frame = self._checked(self._sense(odo, pose, self._true_v[0]))
        return self.frame

    def _read_state(self) -> Pose2D:
        """True pose and (v, ω) of the drive-axle midpoint from one pose read (as Chair.pose/velocity)."""
        chair, cid = self.chair, self.client_id
        com, orn = p.getBasePositionAndOrientation(chair.body_id, physicsClientId=cid)
        pos, orn = p.multiplyTransforms(com, orn, *chair._link_in_com)  # the link frame (Chair.pose3d)
        m = p.getMatrixFromQuaternion(orn, physicsClientId=cid)
        self._pos3, self._m = pos, m  # axle midpoint (m), body rotation row-major (9 floats)
        (vx, vy, _vz), (wx, wy, wz) = p.getBaseVelocity(chair.body_id, physicsClientId=cid)
        rx, ry, rz = pos[0] - com[0], pos[1] - com[1], pos[2] - com[2]
        hx, hy = m[0], m[3]
        norm = math.hypot(hx, hy)
        ux, uy = vx + wy * rz - wz * ry, vy + wz * rx - wx * rz  # v + ω × r, horizontal part
        v = (ux * hx + uy * hy) / norm if norm > 1e-9 else 0.0
        self._true_v = (v, float(wz))
        return Pose2D(float(pos[0]), float(pos[1]), math.atan2(hy, hx))

    def step_command(self, command: Command, estimate: Estimate | None = None):
        """One env step with a command in SI units (for shared-control wrappers); ``estimate``: the
        controller's localiser estimate, whose position σ the supervisor checks (as on the chair)."""
        if self.frame is None:
            raise ConfigError("SidewalkEnv.reset() must be called before stepping")
        self._estimate = estimate
        prev_exec = self._executed
        prev_intent, prev_stick = self._intent, self.frame.joystick
        if self.kidnap is not None and self.kidnapped_at is None and self.t_s >= self.kidnap.at_s - 1e-9:
            self._transport()
        self.apply_command(command)
        self.tick()
        pose = self._pose
        falls = self._falls()
        hits = self._collisions()
        reached = self._update_goal()
        remaining = self._goal_distance(pose)
        progress = self._remaining_m - remaining
        self._remaining_m = remaining
        s, lat = self._tracker.update(pose.x_m, pose.y_m)
        rc, k = self.conf.reward, self._step_consts
        half = k["half_width_m"]
        margins = (
            half + lat - rc.chair_half_width_m if k["right_edge"] else None,
            half - lat - rc.chair_half_width_m if k["left_edge"] else None,
        )
        full = k["full_scale"]
        want = prev_intent if rc.follow_target == "intent" else prev_stick
        terms, cost = reward_terms(
            rc,
            progress_m=progress,
            command=self._executed,
            previous_command=prev_exec,
            wanted=(want.forward * full[0], want.turn * full[1]),
            full_scale=full,
            accel_limits=k["accel_limits"],
            dt_s=k["dt_s"],
            side_margins_m=margins,
            fell=bool(falls),
            collided=bool(hits),
            reached_goal=reached,
        )
        reward = float(sum(terms.values()))
        blocked = self.user.blocked
        terminated = reached or bool(falls) or bool(hits) or blocked
        truncated = not terminated and self.t_s >= self._time_limit_s - 1e-9
        info = self._info(pose, (s, lat), falls, hits, terms, cost, reached)
        info["end_reason"] = end_reason(reached, bool(falls), bool(hits), blocked, truncated)
        info["progress_m"] = progress
        if self.render_mode == "human":
            self.render()
        return self.observer.observe(self.frame), reward, terminated, truncated, info

    # -- internals ----------------------------------------------------------------------------------
    def _transport(self) -> None:
        """§3.7.2: lift the chair and set it down at rest elsewhere (:mod:`wheelenv.kidnap`); the wheel
        encoders are re-zeroed with the wheels, so the odometry measures nothing of the move."""
        pose = self._pose
        down = set_down_pose(self.scenario.user_path_xy, pose.x_m, pose.y_m, self.kidnap)
        self.chair.reset(down.x_m, down.y_m, down.theta_rad, float(self.layout.surface_z(down.x_m, down.y_m)))
        self.encoders.set_wheel_angles(*self.chair.wheel_angles_rad())
        self._executed = (0.0, 0.0)
        self._pose = self._read_state()
        self._tracker.reset(self._pose.x_m, self._pose.y_m)
        self._leg_path.reset(self._pose.x_m, self._pose.y_m)
        self._fall_detector.reference = None
        self._goal_ref = None  # the remaining distance restarts from the new place: no progress reward for the lift
        self._remaining_m = self._goal_distance(self._pose)
        self.user.relocate()
        self.kidnapped_at = down
        log.info("kidnap at %.1f s: chair set down at (%.1f, %.1f) m", self.t_s, down.x_m, down.y_m)

    def _sense(self, odo: Odometry, pose: Pose2D, v_true: float) -> Frame:
        t = self.t_s
        self._pose = pose
        rate = self.gps.conf.rate_hz
        if math.floor(t * rate + 1e-9) > self._gps_k:  # a GPS epoch is due: only then the shadow
            shadow = float(self.layout.shadow_at(pose.x_m, pose.y_m))
            fix = self.gps.sample(t, pose.x_m, pose.y_m, min(max(shadow, 0.0), 1.0))
            self._gps_k = math.floor(t * rate + 1e-9)
            if fix is not None:
                self._fix = fix
        lc = self.conf.laser
        m, (px, py, pz) = self._m, self._pos3
        f, h = lc.forward_m, lc.height_m - self.chair.wheel_radius_m
        mount = (px + m[0] * f + m[2] * h, py + m[3] * f + m[5] * h, pz + m[6] * f + m[8] * h)
        scan = self.laser.scan(t, mount, pose.theta_rad, ignore_body=self.chair.body_id)
        stick = self.user.act(t, pose, v_true)
        self._intent = self.user.last_intent or Joystick(t, 0.0, 0.0)
        return Frame(t, odo, stick, self._fix, scan, False)

    def _falls(self) -> list:
        """This tick's falls (:class:`FallDetector`: each link measured from the surface it should be on),
        the detector skipped when no wheel or castor can be ``fall_drop_m`` below any surface.

        Every surface of the layout is at most the curb top, so if each link's lowest point is above
        curb top - fall_drop_m and the chair is not tilted past the limit, there is no fall, and away
        from a curb cut (whose ramps slope below the curb top) every link stands on the curb top or
        rests on an edge at its height: the detector only learns that. The links' heights come from the
        pose just read and their fixed offsets in the axle frame; pybullet's cached link states (which
        the detector reads) lag them by up to one substep, so the shortcut keeps
        ``FALL_CHECK_MARGIN_M`` in hand.
        """
        c = self.conf
        m, (px, py, pz) = self._m, self._pos3
        if m[8] >= math.cos(c.max_tilt_rad) and not self.layout.near_curb_cut(px, py):
            floor = self.layout.curb_top_z_m - c.fall_drop_m + FALL_CHECK_MARGIN_M
            zx, zy, zz = m[6], m[7], m[8]
            if all(pz + zx * ox + zy * oy + zz * oz - r >= floor for (ox, oy, oz), r in self._link_offsets):
                self._fall_detector.on_top()
                return []
        return self._fall_detector(self.chair)

    def _collisions(self) -> list:
        """``detect_collisions``, skipped when no obstacle or wall is within the chair's reach.

        A contact point needs the two bodies' bounding boxes to overlap; the broadphase query of the
        world box holding the chair's (``_box_*`` turned by the attitude just read) lists every body
        that could be touching it.
        """
        near = self._bodies_near(0.0)
        if self._contact_bodies.isdisjoint(near):
            return []
        return detect_collisions(self.chair, self.world)

    def _bodies_near(self, grow_m: float) -> set[int]:
        """Bodies whose bounding boxes overlap the chair's reach box (``_box_*`` turned by the attitude
        just read) grown by ``grow_m`` (m) on every side."""
        m, (px, py, pz) = self._m, self._pos3
        (cx, cy, cz), (hx, hy, hz) = self._box_centre, self._box_half
        lo, hi = [], []
        for i, o in enumerate((px, py, pz)):
            a, b, c = m[3 * i], m[3 * i + 1], m[3 * i + 2]
            mid = o + a * cx + b * cy + c * cz
            ext = abs(a) * hx + abs(b) * hy + abs(c) * hz + grow_m
            lo.append(mid - ext)
            hi.append(mid + ext)
        near = p.getOverlappingObjects(lo, hi, physicsClientId=self.client_id)
        return {b for b, _link in near} if near is not None else set()

    def obstacle_clearance_m(self, within_m: float) -> float:
        """True distance (m) between the chair's collision shapes and the nearest obstacle or wall, or
        ``within_m`` when none is that close (privileged: for rewards and metrics, not for policies)."""
        best = within_m
        for body in self._contact_bodies.intersection(self._bodies_near(within_m)):
            for pt in p.getClosestPoints(self.chair.body_id, body, within_m, physicsClientId=self.client_id):
                best = min(best, max(float(pt[8]), 0.0))
        return best

    def hole_clearance_m(self, within_m: float) -> float:
        """True horizontal distance (m) from the nearest wheel or castor centre to a hole (0 over one), or
        ``within_m`` when none is that close (privileged: for rewards and metrics, not for policies)."""
        if not self.layout.holes:
            return within_m
        m, (px, py, _) = self._m, self._pos3
        xs = [px + m[0] * ox + m[1] * oy + m[2] * oz for (ox, oy, oz), _ in self._link_offsets]
        ys = [py + m[3] * ox + m[4] * oy + m[5] * oz for (ox, oy, oz), _ in self._link_offsets]
        return float(min(within_m, float(np.min(self.layout.hole_distance(xs, ys)))))

    def _update_goal(self) -> bool:
        """Has the user reached the final goal? Out-and-back: at the far end, turn round for the return."""
        if not self.user.arrived:
            return False
        if self.scenario.return_path_xy is not None and self._leg == 0:
            back = self.scenario.return_path_xy
            self.user.reset(back, Goal(tuple(back[-1].tolist())), self.t_s, self.layout)
            self._leg_path = PathTracker(back)
            self._leg = 1
            self._goal_ref = None
            self._remaining_m = self._goal_distance(self._pose)
            return False
        return self.user.goal.then is None or self.user.goal.change_at_s is None

    def _goal_distance(self, pose: Pose2D) -> float:
        """Metres left to the user's current goal: along the path, then off it to the goal."""
        goal = self.user.goal_at(self.t_s)
        path = self._leg_path
        if goal is not self._goal_ref:  # a new goal (start, change of mind, return leg)
            self._goal_ref = goal
            self._goal_s, off = path.reset(*goal.xy_m)
            self._goal_off = abs(off)
            s, _ = path.reset(pose.x_m, pose.y_m)
            remaining = abs(self._goal_s - s) + self._goal_off
            self._remaining_m = remaining
            return remaining
        s, _ = path.update(pose.x_m, pose.y_m)
        return abs(self._goal_s - s) + self._goal_off

    def _info(self, pose, station, falls, hits, terms, cost, reached) -> dict[str, Any]:
        s, lat = station
        half = 0.5 * self.layout.conf.sidewalk.width_m
        v, w = self._true_v
        t = self.t_s
        events = (
            tuple([f"fall:{e.kind}:{e.link}" for e in falls] + [f"collision:{e.kind}:{e.link}" for e in hits])
            if falls or hits
            else ()
        )
        info: dict[str, Any] = {
            "t_s": t,
            "x_m": pose.x_m,
            "y_m": pose.y_m,
            "theta_rad": pose.theta_rad,
            "v_m_s": v,
            "omega_rad_s": w,
            "s_m": s,
            "lateral_m": lat,
            "margin_right_m": half + lat,
            "margin_left_m": half - lat,
            "goal_distance_m": self._remaining_m,
            "goal_xy_m": tuple(self.user.goal_at(t).xy_m),
            "command_v_m_s": self._executed[0],
            "command_omega_rad_s": self._executed[1],
            "intent_forward": self._intent.forward,
            "intent_turn": self._intent.turn,
            "fall": bool(falls),
            "blocked": self.user.blocked,
            "collision": bool(hits),
            "reached_goal": reached,
            "is_success": reached,
            "events": events,
            "reward_terms": terms,
            "cost": cost,
            "episode_seed": self.episode_seed,
            "scenario": self.scenario.name,
            "world_redraws": self.scenario.redraws,
            "user": self.user_conf.name,
        }
        info["last_line"] = self.last_line is not None
        if self.last_line is not None:
            info.update(self.last_line.info())
        gps = self._fix  # the receiver's latest fix, withheld from the controller or not
        if self.gps.last_error_m is not None and gps is not None and gps.has_fix:
            info["gps_error_m"] = math.hypot(*self.gps.last_error_m)
        info.update(self.user.info())
        return info

    # -- rendering, pickling, closing ----------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode (use rgb_array or human)")
            return None
        if self.chair is None:
            raise ConfigError("SidewalkEnv.reset() must be called before render()")
        pos, _ = self.chair.pose3d()
        img = camera_image(self.client_id, self.chair.pose(), float(pos[2]), self.conf.render)
        if self.render_mode == "rgb_array":
            return img
        if self._viewer is None:
            self._viewer = HumanViewer()
        self._viewer.show(img)
        return None

    def __reduce__(self):
        """Pickle = the constructor arguments (a new physics client on load; reset it before use)."""
        return (_make, (dict(self._init_kwargs),))

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        if not self._closed:
            self._closed = True
            with contextlib.suppress(p.error):  # already gone
                p.disconnect(physicsClientId=self.client_id)
