"""The simulated powered wheelchair: a pybullet multibody driven by two velocity-controlled wheels.

Rear-wheel drive (``assets/wheelchair.urdf``): two driven wheels (r = 0.17 m, track 0.55 m) and two
front castors modelled as low-friction spheres on fixed joints. Spheres rather than swivel + wheel
joints because a swivel castor adds two joints each and, at a 100 Hz physics rate, flutters
(shimmy) and needs more solver iterations; a sphere with friction 0.05 gives the same near-zero
lateral and rolling resistance of a free castor, drops off a curb the same way and costs nothing.

``command(v, omega)`` is the chair's motor controller: clipping to the ``ChairConf`` limits, an
acceleration ramp, differential-drive inverse kinematics, then one VELOCITY_CONTROL call with the
wheel torque limit. Everything else (acceleration under load, slip in turns, dropping off a curb)
comes from the physics. Pose and speeds are those of the drive-axle midpoint, in the world (ENU).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from classic.errors import ConfigError
from classic.localization.ekf import SlipModel
from classic.types import Pose2D

URDF_PATH = Path(__file__).resolve().parent / "assets" / "wheelchair.urdf"
WHEEL_LINKS = ("left_wheel", "right_wheel")
CASTOR_LINKS = ("left_castor", "right_castor")
SEAT_LINK = "seat"
ODOMETRY_SLIP = SlipModel(spot_rel_sigma=0.3, spot_drift_m_rad=0.02)
"""What this chair's odometry does beyond its encoders' model in turns on the spot, for the localiser
(docs/experiments.md, 2026-12-25): it turns 4-10 % more than its wheels say, yaws by itself on a
cross-slope and its centre drifts. The speed scale state (``speed_scale_sigma``) is left off: on city
blocks and the 880 m walk it let the GPS bias's wander into the position (tuning seeds 7000-7019)."""


@dataclass(frozen=True)
class ChairConf:
    """Limits and physical parameters of the chair (SI units)."""

    max_speed_m_s: float = 1.7
    """Top forward speed of a powered chair (~6 km/h)."""
    max_reverse_m_s: float = 0.6
    max_accel_m_s2: float = 1.0
    """Ramp of the commanded linear speed (speeding up, and braking unless ``max_decel_m_s2``)."""
    max_decel_m_s2: float | None = None
    """Ramp of the commanded linear speed toward zero (the motor controller's braking); None: the
    same as ``max_accel_m_s2``."""
    max_omega_rad_s: float = 1.5
    max_alpha_rad_s2: float = 3.0
    """Ramp of the commanded yaw rate."""
    wheel_torque_nm: float = 40.0
    """Torque limit of each drive motor at the wheel."""
    wheel_friction: float = 0.9
    """Lateral (Coulomb) friction of the tyres; pybullet multiplies it by the ground's (1.0)."""
    castor_friction: float = 0.05
    mass_kg: float = 120.0
    """Chair + user; the seat/user link absorbs the difference from the URDF's 120 kg."""
    control_dt_s: float = 0.1
    """Control period the acceleration ramps assume (10 Hz)."""

    def __post_init__(self) -> None:
        for name in (
            "max_speed_m_s",
            "max_accel_m_s2",
            "max_omega_rad_s",
            "max_alpha_rad_s2",
            "wheel_torque_nm",
            "mass_kg",
            "control_dt_s",
        ):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"ChairConf.{name} must be > 0, got {getattr(self, name)}")
        if self.max_decel_m_s2 is not None and not self.max_decel_m_s2 > 0.0:
            raise ConfigError(f"ChairConf.max_decel_m_s2 must be > 0 or null, got {self.max_decel_m_s2}")
        for name in ("max_reverse_m_s", "wheel_friction", "castor_friction"):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"ChairConf.{name} must be >= 0, got {getattr(self, name)}")
        if self.mass_kg <= 60.0:
            raise ConfigError(f"ChairConf.mass_kg must exceed the 50 kg frame + wheels, got {self.mass_kg}")


@dataclass(frozen=True)
class MountPose:
    """World pose of a sensor mount on the chair: position (m) and the chair body's attitude."""

    xyz_m: np.ndarray
    rotation: np.ndarray
    """3x3 rotation, columns = body x (forward), y (left), z (up) axes in the world."""
    yaw_rad: float
    pitch_rad: float
    """Nose-down positive (REP-103 pitch about body y)."""
    roll_rad: float


class Chair:
    """The chair body in one pybullet client. Call ``command`` once per control step."""

    def __init__(self, client_id: int, conf: ChairConf | None = None, urdf_path: str | Path | None = None):
        self.client_id = client_id
        self.conf = conf or ChairConf()
        path = Path(urdf_path) if urdf_path is not None else URDF_PATH
        if not path.is_file():
            raise ConfigError(f"chair URDF not found: {path}")
        self.body_id = p.loadURDF(
            str(path), basePosition=(0, 0, 1), flags=p.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=client_id
        )
        self.link_ids: dict[str, int] = {}
        for j in range(p.getNumJoints(self.body_id, physicsClientId=client_id)):
            info = p.getJointInfo(self.body_id, j, physicsClientId=client_id)
            self.link_ids[info[12].decode()] = j
        missing = [n for n in (*WHEEL_LINKS, *CASTOR_LINKS, SEAT_LINK) if n not in self.link_ids]
        if missing:
            raise ConfigError(f"{path}: missing links {', '.join(missing)}")
        self.wheel_joint_ids = [self.link_ids[n] for n in WHEEL_LINKS]
        self._measure_geometry()
        self._apply_dynamics()
        self._v_cmd = 0.0
        self._w_cmd = 0.0

    # -- set-up -------------------------------------------------------------------------------
    def _measure_geometry(self) -> None:
        cid, b = self.client_id, self.body_id
        left = p.getJointInfo(b, self.link_ids["left_wheel"], physicsClientId=cid)[14]
        right = p.getJointInfo(b, self.link_ids["right_wheel"], physicsClientId=cid)[14]
        self.track_m = float(left[1] - right[1])
        shape = p.getCollisionShapeData(b, self.link_ids["left_wheel"], physicsClientId=cid)[0]
        self.wheel_radius_m = float(shape[3][1])
        castor = p.getCollisionShapeData(b, self.link_ids["left_castor"], physicsClientId=cid)[0]
        self.castor_radius_m = float(castor[3][0])
        # the base "position" pybullet reports is the chassis' centre of mass: keep the offset
        # from the URDF link frame (drive-axle midpoint) to it.
        info = p.getDynamicsInfo(b, -1, physicsClientId=cid)
        self._com_in_link = (tuple(info[3]), tuple(info[4]))
        self._link_in_com = p.invertTransform(*self._com_in_link)

    def _apply_dynamics(self) -> None:
        cid, b, c = self.client_id, self.body_id, self.conf
        other = sum(
            p.getDynamicsInfo(b, j, physicsClientId=cid)[0]
            for j in [-1, *self.link_ids.values()]
            if j != self.link_ids[SEAT_LINK]
        )
        p.changeDynamics(b, self.link_ids[SEAT_LINK], mass=c.mass_kg - other, physicsClientId=cid)
        for name in WHEEL_LINKS:
            p.changeDynamics(
                b,
                self.link_ids[name],
                lateralFriction=c.wheel_friction,
                rollingFriction=0.0,
                spinningFriction=0.0,
                physicsClientId=cid,
            )
        for name in CASTOR_LINKS:
            p.changeDynamics(
                b,
                self.link_ids[name],
                lateralFriction=c.castor_friction,
                rollingFriction=0.0,
                spinningFriction=0.0,
                physicsClientId=cid,
            )
        for j in (-1, self.link_ids[SEAT_LINK]):
            p.changeDynamics(b, j, lateralFriction=0.5, physicsClientId=cid)
        for j in [-1, *self.link_ids.values()]:
            p.changeDynamics(b, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)

    @property
    def total_mass_kg(self) -> float:
        cid, b = self.client_id, self.body_id
        links = [-1, *self.link_ids.values()]
        return float(sum(p.getDynamicsInfo(b, j, physicsClientId=cid)[0] for j in links))

    # -- state --------------------------------------------------------------------------------
    def reset(self, x_m: float, y_m: float, theta_rad: float, z_ground_m: float = 0.0) -> None:
        """Place the chair level, at rest, axle midpoint above (x, y), wheels just touching."""
        cid, b = self.client_id, self.body_id
        z = z_ground_m + self.wheel_radius_m + 1e-3
        q = p.getQuaternionFromEuler((0.0, 0.0, theta_rad))
        com_pos, com_orn = p.multiplyTransforms((x_m, y_m, z), q, *self._com_in_link)
        p.resetBasePositionAndOrientation(b, com_pos, com_orn, physicsClientId=cid)
        p.resetBaseVelocity(b, (0, 0, 0), (0, 0, 0), physicsClientId=cid)
        for j in self.wheel_joint_ids:
            p.resetJointState(b, j, 0.0, 0.0, physicsClientId=cid)
        self._v_cmd = 0.0
        self._w_cmd = 0.0
        self._send(0.0, 0.0)

    def _link_frame(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        pos, orn = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client_id)
        return p.multiplyTransforms(pos, orn, *self._link_in_com)

    def pose3d(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) of the axle midpoint and the body rotation matrix (3, 3)."""
        pos, orn = self._link_frame()
        rot = np.array(p.getMatrixFromQuaternion(orn, physicsClientId=self.client_id)).reshape(3, 3)
        return np.array(pos), rot

    def pose(self) -> Pose2D:
        """True planar pose of the axle midpoint: ENU metres, yaw CCW from east."""
        pos, rot = self.pose3d()
        return Pose2D(float(pos[0]), float(pos[1]), math.atan2(rot[1, 0], rot[0, 0]))

    def velocity(self) -> tuple[float, float]:
        """True (v forward m/s, yaw rate rad/s) of the axle midpoint."""
        cid, b = self.client_id, self.body_id
        com_pos, _ = p.getBasePositionAndOrientation(b, physicsClientId=cid)
        lin, ang = p.getBaseVelocity(b, physicsClientId=cid)
        pos, rot = self.pose3d()
        vel = np.array(lin) + np.cross(np.array(ang), pos - np.array(com_pos))
        heading = rot[:, 0].copy()
        heading[2] = 0.0
        norm = np.linalg.norm(heading)
        v = float(vel @ heading / norm) if norm > 1e-9 else 0.0
        return v, float(ang[2])

    def wheel_angles_rad(self) -> tuple[float, float]:
        """Cumulative (left, right) wheel joint angles, + forward (for the encoder model)."""
        states = p.getJointStates(self.body_id, self.wheel_joint_ids, physicsClientId=self.client_id)
        return float(states[0][0]), float(states[1][0])

    def wheel_rates_rad_s(self) -> tuple[float, float]:
        states = p.getJointStates(self.body_id, self.wheel_joint_ids, physicsClientId=self.client_id)
        return float(states[0][1]), float(states[1][1])

    def tilt_rad(self) -> float:
        """Angle between the body's up axis and the world vertical."""
        _, rot = self.pose3d()
        return math.acos(max(-1.0, min(1.0, float(rot[2, 2]))))

    def link_positions(self, names: tuple[str, ...] = WHEEL_LINKS + CASTOR_LINKS) -> dict[str, np.ndarray]:
        """World positions of the centres of the named links."""
        ids = [self.link_ids[n] for n in names]
        states = p.getLinkStates(self.body_id, ids, physicsClientId=self.client_id)
        return {n: np.array(s[0]) for n, s in zip(names, states, strict=True)}

    def laser_pose(self, height_m: float, forward_m: float) -> MountPose:
        """Pose of a mount ``forward_m`` ahead of the axle, ``height_m`` above the ground (when level)."""
        pos, rot = self.pose3d()
        xyz = pos + rot @ np.array([forward_m, 0.0, height_m - self.wheel_radius_m])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        pitch = math.asin(max(-1.0, min(1.0, -float(rot[2, 0]))))
        roll = math.atan2(float(rot[2, 1]), float(rot[2, 2]))
        return MountPose(xyz, rot, yaw, pitch, roll)

    # -- control ------------------------------------------------------------------------------
    @property
    def commanded(self) -> tuple[float, float]:
        """The ramped (v, omega) sent to the motors at the last ``command``."""
        return self._v_cmd, self._w_cmd

    def command(self, v_m_s: float, omega_rad_s: float) -> tuple[float, float]:
        """Set the motor targets for the next control period; returns the (v, omega) applied.

        The request is clipped to the speed and turn-rate limits, ramped by the acceleration
        limits over ``conf.control_dt_s``, then scaled down (same curvature) so that no wheel
        exceeds the top speed.
        """
        c = self.conf
        if not (math.isfinite(v_m_s) and math.isfinite(omega_rad_s)):
            raise ConfigError(f"chair command must be finite, got ({v_m_s}, {omega_rad_s})")
        v = min(max(v_m_s, -c.max_reverse_m_s), c.max_speed_m_s)
        w = min(max(omega_rad_s, -c.max_omega_rad_s), c.max_omega_rad_s)
        dv = c.max_accel_m_s2 * c.control_dt_s
        dv_brake = (c.max_accel_m_s2 if c.max_decel_m_s2 is None else c.max_decel_m_s2) * c.control_dt_s
        dw = c.max_alpha_rad_s2 * c.control_dt_s
        down, up = (dv_brake, dv) if self._v_cmd >= 0.0 else (dv, dv_brake)
        v = min(max(v, self._v_cmd - down), self._v_cmd + up)
        w = min(max(w, self._w_cmd - dw), self._w_cmd + dw)
        half = 0.5 * self.track_m
        peak = max(abs(v - w * half), abs(v + w * half))
        if peak > c.max_speed_m_s:
            scale = c.max_speed_m_s / peak
            v, w = v * scale, w * scale
        self._v_cmd, self._w_cmd = v, w
        self._send(v, w)
        return v, w

    def _send(self, v: float, w: float) -> None:
        half = 0.5 * self.track_m
        r = self.wheel_radius_m
        targets = [(v - w * half) / r, (v + w * half) / r]
        torque = self.conf.wheel_torque_nm
        p.setJointMotorControlArray(
            self.body_id,
            self.wheel_joint_ids,
            p.VELOCITY_CONTROL,
            targetVelocities=targets,
            forces=[torque, torque],
            physicsClientId=self.client_id,
        )
