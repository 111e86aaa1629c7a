"""EKF cores for the chair's pose (§3.3-3.6, App. A): the thesis' 3-state filter and a 5-state one
that adds the GPS bias as Gauss-Markov states. Built on :class:`filterpy.kalman.ExtendedKalmanFilter`
(its ``predict_x`` overridden with the unicycle model, its Joseph-form ``update`` used as is).

State, ENU metres about the route datum and radians CCW from east:
``[x_m, y_m, theta_rad]`` (thesis) or ``[x_m, y_m, theta_rad, bias_x_m, bias_y_m, s_omega, k_omega_rad_m]``
(improved: GPS bias as Gauss-Markov states, then the wheel calibration as random constants).
Inputs: measured (V, Ω) over one odometry period Δt (§3.3, eqs 3.6-3.8). Measurement: a projected
GPS position (x, y) in the same frame (§3.5).

Thesis errata, implemented corrected (each also cited at the line concerned):

* §3.4, A_k: printed ``A[0,2] = +V sin(θ) Δt``; the derivative of x + V cos(θ) Δt is
  ``-V sin(θ) Δt`` (the thesis' own eq. 3.27 has the minus). ``A[1,2] = +V cos(θ) Δt`` is right.
* §3.4, G_k: printed ``-Δt cos(θ) Δt`` (Δt twice) and an overall minus; the noise Jacobian is
  ``[[cos θ Δt, 0], [sin θ Δt, 0], [0, Δt]]`` (the sign cancels in G Q Gᵀ anyway).
* §3.4, covariance prediction: printed ``P = A P Aᵀ - G Q Gᵀ``; process noise adds: ``+ G Q Gᵀ``.
* §3.6: printed ``S = H P_k Hᵀ + R`` with the *previous posterior* P_k and ``K = P_p H S⁻¹`` (a 3x3
  times a 2x3: undefined); correct ``S = H P⁻ Hᵀ + R``, ``K = P⁻ Hᵀ S⁻¹`` with the predicted P⁻.
* §3.6: printed ``P = P_p - K S + Kᵀ``; the update is ``P = P⁻ - K S Kᵀ``; we use the Joseph form
  ``(I - K H) P⁻ (I - K H)ᵀ + K R Kᵀ`` (App. A eq. A.11), which stays symmetric positive.
* App. A eq. A.17: printed ``(Hᵀ P⁻ Hᵀ + R)⁻¹``; correct ``(H P⁻ Hᵀ + R)⁻¹``. Eq. A.21 lacks the
  transpose on the last K. Eq. A.24 prints ``x̂_k e_k`` for ``φ_k e_k``.
* §3.3 eq. 3.9 and §3.4 list Ω̂_k as the third state; the state is the heading Θ̂_k.

σ_V = 0.0022 and σ_Ω = 0.0135 (§3.7.4; printed "Ω_V") are the standard deviations of the white noise
on the *measured speeds* w_V (m/s) and w_Ω (rad/s) of eqs 3.10-3.12, one draw per odometry period;
Q = diag(σ_V², σ_Ω²) (§3.4) is mapped to the state by G, whose entries carry Δt.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from classic.types import wrap_angle

CHI2_2DOF_999 = 13.815510557964274
"""χ²(2 dof) quantile at 99.9 %: -2 ln(0.001)."""


def chi2_2dof(prob: float) -> float:
    """Quantile of χ² with 2 degrees of freedom (closed form: -2 ln(1 - p))."""
    if not 0.0 < prob < 1.0:
        raise ValueError(f"gate probability must be in (0, 1), got {prob}")
    return -2.0 * math.log1p(-prob)


def chi2_1dof(prob: float) -> float:
    """Quantile of χ² with 1 degree of freedom: (√2 erf⁻¹(p))²."""
    if not 0.0 < prob < 1.0:
        raise ValueError(f"gate probability must be in (0, 1), got {prob}")
    from scipy.special import erfinv

    return 2.0 * float(erfinv(prob)) ** 2


def unicycle(pose: np.ndarray, v_m_s: float, omega_rad_s: float, dt_s: float) -> np.ndarray:
    """Odometry motion model, eqs 3.16-3.18: Euler step from the heading at the start of the period."""
    x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
    return np.array(
        [
            x + v_m_s * math.cos(theta) * dt_s,
            y + v_m_s * math.sin(theta) * dt_s,
            theta + omega_rad_s * dt_s,
        ]
    )


def jacobian_state(theta_rad: float, v_m_s: float, dt_s: float) -> np.ndarray:
    """A_k = ∂f/∂(x, y, θ) of :func:`unicycle` (§3.4, eq. 3.35, sign corrected)."""
    return np.array(
        [
            # §3.4 prints +V sin(θ) Δt here; d/dθ [V cos(θ) Δt] = -V sin(θ) Δt (cf. its own eq. 3.27).
            [1.0, 0.0, -v_m_s * math.sin(theta_rad) * dt_s],
            [0.0, 1.0, v_m_s * math.cos(theta_rad) * dt_s],
            [0.0, 0.0, 1.0],
        ]
    )


def jacobian_noise(theta_rad: float, dt_s: float) -> np.ndarray:
    """G_k = ∂f/∂(w_V, w_Ω) (§3.4; the thesis prints Δt twice in column 1 and a spurious minus)."""
    return np.array(
        [
            [math.cos(theta_rad) * dt_s, 0.0],
            [math.sin(theta_rad) * dt_s, 0.0],
            [0.0, dt_s],
        ]
    )


class _UnicycleEkf(ExtendedKalmanFilter):
    """filterpy EKF whose state prediction is the nonlinear unicycle (plus bias decay, calibration)."""

    def __init__(self, dim_x: int, i_bias: int | None, i_cal: int | None, i_slip: int | None) -> None:
        super().__init__(dim_x=dim_x, dim_z=2)
        self._u = (0.0, 0.0, 0.0)
        self._phi = 1.0
        self._i_bias = i_bias
        self._i_cal = i_cal
        self._i_speed = i_slip

    def predict_x(self, u=0) -> None:
        v, omega, dt = self._u
        x = self.x
        if self._i_cal is not None:
            c = self._i_cal
            omega = omega * (1.0 - x[c, 0]) - x[c + 1, 0] * v
        if self._i_speed is not None:
            v = v * (1.0 - x[self._i_speed, 0])
        x[:3, 0] = unicycle(x[:3, 0], v, omega, dt)
        if self._i_bias is not None:
            b = self._i_bias
            x[b : b + 2, 0] *= self._phi


@dataclass(frozen=True)
class SlipModel:
    """Odometry errors of a real chair beyond the white noise and the calibration constants (all off at 0).

    Measured on the simulated chair (docs/experiments.md, 2026-12-25): wheels slip and castors scrub, so
    the distance the wheels report is off by ~1-3 % while the chair weaves, and in turns on the spot the
    chair turns 4-10 % more than its wheels say and yaws by itself on a cross-slope, its centre drifting
    by millimetres per second:

    * ``speed_scale_sigma``: prior σ of the speed scale error s_v, a state (V_true = V_meas (1 - s_v)),
      relative; ``speed_scale_walk``: its random walk, 1/√s (the slip changes with the ground);
    * ``spot_rel_sigma``: white yaw-rate noise relative to |Ω| in turns on the spot, × g with
      g = max(0, 1 - |V| / (|Ω| ``half_track_m``)): 1 turning on the spot, 0 once the inner wheel no
      longer turns backwards (driving turns keep ``omega_rel_sigma``);
    * ``spot_drift_m_rad``: white noise on each position axis per radian turned on the spot (× g), m/rad.
    """

    speed_scale_sigma: float = 0.0
    speed_scale_walk: float = 0.0
    spot_rel_sigma: float = 0.0
    spot_drift_m_rad: float = 0.0
    half_track_m: float = 0.275

    def __post_init__(self) -> None:
        values = (self.speed_scale_sigma, self.speed_scale_walk, self.spot_rel_sigma, self.spot_drift_m_rad)
        if not all(math.isfinite(v) and v >= 0.0 for v in values):
            raise ValueError(f"slip model standard deviations must be finite and >= 0, got {values}")
        if not self.half_track_m > 0.0:
            raise ValueError(f"half_track_m must be > 0, got {self.half_track_m}")

    def spot_weight(self, v_m_s: float, omega_rad_s: float) -> float:
        """g in [0, 1]: how much of a turn on the spot the motion (V m/s, Ω rad/s) is."""
        turn = abs(omega_rad_s) * self.half_track_m
        return max(0.0, 1.0 - abs(v_m_s) / turn) if turn > 0.0 else 0.0


class PoseEkf:
    """EKF over (x, y, θ), optionally a Gauss-Markov GPS bias (b_x, b_y) and odometry calibration.

    ``sigma_v_m_s``/``sigma_omega_rad_s``: speed-noise standard deviations (thesis σ_V, σ_Ω).
    ``bias_sigma_m``: stationary standard deviation of each bias axis; ``bias_tau_s``: its correlation
    time. ``with_odo_cal`` adds two random constants of the wheel calibration: the yaw-rate scale
    error s_ω and the heading drift per metre k_ω (rad/m, unequal wheel radii), with
    Ω_true = Ω_meas (1 - s_ω) - k_ω V_meas; ``cal_sigmas`` are their prior standard deviations.
    ``omega_rel_sigma`` adds white yaw-rate noise proportional to |Ω| (slip in turns, §3.7.1).
    ``slip`` (:class:`SlipModel`) adds the noise of turns on the spot and appends the speed scale s_v when
    its prior σ is not 0. With the defaults the filter is the thesis' 3-state EKF.
    """

    def __init__(
        self,
        sigma_v_m_s: float,
        sigma_omega_rad_s: float,
        with_bias: bool = False,
        bias_sigma_m: float = 1.0,
        bias_tau_s: float = 600.0,
        with_odo_cal: bool = False,
        cal_sigmas: tuple[float, float] = (0.02, 0.01),
        omega_rel_sigma: float = 0.0,
        slip: SlipModel | None = None,
    ) -> None:
        if min(sigma_v_m_s, sigma_omega_rad_s, bias_sigma_m, omega_rel_sigma, *cal_sigmas) < 0 or bias_tau_s <= 0:
            raise ValueError("noise standard deviations must be >= 0 and bias_tau_s > 0")
        self.with_bias = with_bias
        self.i_bias = 3 if with_bias else None
        self.i_cal = 3 + 2 * with_bias if with_odo_cal else None
        self.slip = slip or SlipModel()
        n = 3 + 2 * with_bias + 2 * with_odo_cal
        self.i_speed = n if self.slip.speed_scale_sigma > 0.0 else None
        self.dim = n + (self.i_speed is not None)
        self.q_speed = np.diag([sigma_v_m_s**2, sigma_omega_rad_s**2])
        self.bias_sigma_m = bias_sigma_m
        self.bias_tau_s = bias_tau_s
        self.cal_sigmas = cal_sigmas
        self.omega_rel_sigma = omega_rel_sigma
        self.kf = _UnicycleEkf(self.dim, self.i_bias, self.i_cal, self.i_speed)
        self.H = np.zeros((2, self.dim))
        self.H[0, 0] = self.H[1, 1] = 1.0
        if with_bias:
            self.H[0, 3] = self.H[1, 4] = 1.0
        self._F = np.eye(self.dim)
        self._Q = np.zeros((self.dim, self.dim))

    # -- state access -------------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """State vector (a copy), shape (dim,)."""
        return self.kf.x[:, 0].copy()

    @property
    def P(self) -> np.ndarray:
        """State covariance (a copy), shape (dim, dim)."""
        return self.kf.P.copy()

    def add_state(self, cross: np.ndarray, var: float) -> int:
        """Append a random constant (estimate 0, variance ``var``, covariance ``cross`` (dim,) with the
        current states), e.g. the error of a learned landmark; returns its index."""
        n = self.dim
        cross = np.asarray(cross, float).reshape(n)
        if not (math.isfinite(var) and var > 0.0 and np.all(np.isfinite(cross))):
            raise ValueError(f"a new state needs a finite variance > 0, got {var!r}")
        x = np.append(self.kf.x[:, 0], 0.0)
        P = np.zeros((n + 1, n + 1))
        P[:n, :n] = self.kf.P
        P[n, :n] = P[:n, n] = cross
        P[n, n] = var
        self.kf = _UnicycleEkf(n + 1, self.i_bias, self.i_cal, self.i_speed)
        self.dim = n + 1
        self.H = np.hstack([self.H, np.zeros((2, 1))])
        self._F = np.eye(n + 1)
        self._Q = np.zeros((n + 1, n + 1))
        self.set_state(x, P)
        return n

    def set_state(self, x: np.ndarray, P: np.ndarray) -> None:
        """Overwrite state and covariance (re-initialisation, restart)."""
        x = np.asarray(x, float).reshape(-1)
        P = np.asarray(P, float)
        if x.shape != (self.dim,) or P.shape != (self.dim, self.dim):
            raise ValueError(f"state must be ({self.dim},) and covariance ({self.dim},{self.dim})")
        self.kf.x = x.reshape(-1, 1).copy()
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])
        self.kf.P = 0.5 * (P + P.T)

    # -- prediction ---------------------------------------------------------------------------------
    def transition(self, v_m_s: float, omega_rad_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, Q) of one period about the current state: F = ∂f/∂x, Q = G Q_speed Gᵀ (+ bias noise)."""
        theta = float(self.kf.x[2, 0])
        F = self._F
        v_true = v_m_s if self.i_speed is None else v_m_s * (1.0 - float(self.kf.x[self.i_speed, 0]))
        F[:3, :3] = jacobian_state(theta, v_true, dt_s)
        G = jacobian_noise(theta, dt_s)
        Q = self._Q
        q = self.q_speed
        if self.omega_rel_sigma:
            q = q.copy()
            q[1, 1] += (self.omega_rel_sigma * omega_rad_s) ** 2
        # §3.4 prints "P = A P A' - G Q G'": the process noise must be added (+ G Q G').
        Q[:3, :3] = G @ q @ G.T
        self._slip_transition(F, Q, theta, v_m_s, omega_rad_s, dt_s)
        if self.i_bias is not None:
            b = self.i_bias
            phi = math.exp(-dt_s / self.bias_tau_s)
            F[b, b] = F[b + 1, b + 1] = phi
            Q[b, b] = Q[b + 1, b + 1] = self.bias_sigma_m**2 * (1.0 - phi * phi)  # first-order Gauss-Markov
        if self.i_cal is not None:
            c = self.i_cal
            F[2, c] = -omega_rad_s * dt_s  # ∂θ'/∂s_ω
            F[2, c + 1] = -v_m_s * dt_s  # ∂θ'/∂k_ω
        return F, Q

    def _slip_transition(
        self, F: np.ndarray, Q: np.ndarray, theta: float, v_m_s: float, omega_rad_s: float, dt_s: float
    ) -> None:
        """The :class:`SlipModel` rows of F and Q (nothing when the model is off)."""
        slip = self.slip
        if self.i_speed is not None:
            s = self.i_speed
            F[0, s] = -v_m_s * math.cos(theta) * dt_s  # ∂x'/∂s_v
            F[1, s] = -v_m_s * math.sin(theta) * dt_s
            Q[s, s] = slip.speed_scale_walk**2 * dt_s
        if not (slip.spot_rel_sigma or slip.spot_drift_m_rad):
            return
        turned = slip.spot_weight(v_m_s, omega_rad_s) * abs(omega_rad_s) * dt_s  # rad turned on the spot
        if turned > 0.0:
            Q[2, 2] += (slip.spot_rel_sigma * turned) ** 2
            Q[0, 0] += (slip.spot_drift_m_rad * turned) ** 2
            Q[1, 1] += (slip.spot_drift_m_rad * turned) ** 2

    def predict(self, v_m_s: float, omega_rad_s: float, dt_s: float) -> None:
        """Propagate over one odometry period: x⁻ = f(x, u), P⁻ = F P Fᵀ + G Q Gᵀ."""
        if dt_s < 0:
            raise ValueError(f"negative odometry period {dt_s}")
        F, Q = self.transition(v_m_s, omega_rad_s, dt_s)
        self.kf.F = F
        self.kf.Q = Q
        self.kf._u = (v_m_s, omega_rad_s, dt_s)
        self.kf._phi = F[3, 3] if self.with_bias else 1.0
        self.kf.predict()
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])

    # -- update -------------------------------------------------------------------------------------
    def innovation(self, z_xy: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(y, S, NIS) of a position fix before it is applied: y = z - H x⁻, S = H P⁻ Hᵀ + R."""
        y = np.asarray(z_xy, float).reshape(2) - (self.H @ self.kf.x)[:, 0]
        S = self.H @ self.kf.P @ self.H.T + R
        nis = float(y @ np.linalg.solve(S, y))
        return y, S, nis

    def update(self, z_xy: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Apply a position fix (filterpy's Joseph-form update, App. A eq. A.11); returns the gain K."""
        H = self.H
        self.kf.update(np.asarray(z_xy, float).reshape(2, 1), lambda _x: H, lambda x: H @ x, R=R)
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])
        P = self.kf.P
        self.kf.P = 0.5 * (P + P.T)  # Joseph form is symmetric in exact arithmetic; remove round-off
        return self.kf.K

    def update_heading(self, z_theta_rad: float, r_rad2: float, gate: float = math.inf) -> tuple[float, bool]:
        """Scalar heading measurement (e.g. GPS course over ground), Joseph form; returns (NIS, applied).

        Innovation ``y = wrap(z - θ⁻)``, ``s = P_θθ + r``; applied only when ``y² / s <= gate``.
        """
        h = np.zeros(self.dim)
        h[2] = 1.0
        nis, applied = self.update_scalar(h, wrap_angle(float(z_theta_rad) - float(self.kf.x[2, 0])), r_rad2, gate)
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])
        return nis, applied

    def update_scalar(self, h: np.ndarray, y: float, r: float, gate: float = math.inf) -> tuple[float, bool]:
        """A scalar linear(ised) measurement with row ``h`` (dim,) and innovation ``y``, variance ``r``;
        Joseph form (App. A eq. A.11), applied only when the NIS ``y² / s <= gate``; returns (NIS, applied)."""
        P = self.kf.P
        ph = P @ h
        s = float(h @ ph) + r
        nis = y * y / s
        if nis > gate:
            return nis, False
        k = (ph / s)[:, None]  # K = P hᵀ s⁻¹
        self.kf.x += k * y
        ikh = np.eye(self.dim) - k @ h[None, :]
        P = ikh @ P @ ikh.T + r * (k @ k.T)
        self.kf.P = 0.5 * (P + P.T)
        return nis, True

    def init_bias_from_fix(self, z_xy: np.ndarray, R: np.ndarray) -> None:
        """Set the bias from a fix taken where the pose is known: b = z - (x, y), Cov = P_xy + R.

        This is the Kalman update with a diffuse bias prior; it leaves the pose untouched and keeps
        the correlation Cov(e_b, e_pose) = -P_xy,pose.
        """
        if not self.with_bias:
            raise ValueError("this filter has no bias states")
        x = self.kf.x
        P = self.kf.P
        z = np.asarray(z_xy, float).reshape(2)
        x[3:5, 0] = z - x[0:2, 0]
        P[3:5, :] = 0.0
        P[:, 3:5] = 0.0
        others = [i for i in range(self.dim) if i not in (3, 4)]
        P[3:5, 3:5] = P[0:2, 0:2] + R
        P[np.ix_([3, 4], others)] = -P[np.ix_([0, 1], others)]
        P[np.ix_(others, [3, 4])] = -P[np.ix_(others, [0, 1])]
        self.kf.P = 0.5 * (P + P.T)


def pose_cov_from_fix(P: np.ndarray, R: np.ndarray, sigma_theta_rad: float, with_bias: bool) -> np.ndarray:
    """Covariance after taking (x, y) = fix - bias: Cov(e_xy) = R + P_bb, Cov(e_xy, e_b) = -P_bb.
    Calibration states (after the bias) keep their covariance, uncorrelated with the new pose."""
    out = np.zeros_like(P)
    out[2, 2] = sigma_theta_rad**2
    c = 5 if with_bias else 3
    out[c:, c:] = P[c:, c:]
    if with_bias:
        Pbb = P[3:5, 3:5]
        out[3:5, 3:5] = Pbb
        out[0:2, 0:2] = R + Pbb
        out[0:2, 3:5] = -Pbb
        out[3:5, 0:2] = -Pbb
    else:
        out[0:2, 0:2] = R
    return out


def dead_reckon(pose: np.ndarray, odometry) -> np.ndarray:
    """One unicycle step of (x, y, θ) with an Odometry sample, heading wrapped."""
    out = unicycle(pose, odometry.v_m_s, odometry.omega_rad_s, odometry.dt_s)
    out[2] = wrap_angle(out[2])
    return out


@dataclass(frozen=True)
class UpdateRecord:
    """One GPS update attempt, for plots (thesis Fig 3.8, 3.10b) and diagnostics."""

    t_s: float
    z: np.ndarray
    innovation: np.ndarray
    S: np.ndarray
    nis: float
    accepted: bool
    K: np.ndarray | None
    P: np.ndarray


class FilterHistory:
    """Bounded history: P after every step (Fig 3.7, 3.10a) and every GPS update attempt."""

    def __init__(self, maxlen: int) -> None:
        self.maxlen = maxlen
        self.steps: deque[tuple[float, np.ndarray, np.ndarray]] = deque(maxlen=maxlen)
        self.updates: deque[UpdateRecord] = deque(maxlen=maxlen)

    def step(self, t_s: float, x: np.ndarray, P: np.ndarray) -> None:
        if self.maxlen:
            self.steps.append((t_s, x, P))

    def update(self, record: UpdateRecord) -> None:
        if self.maxlen:
            self.updates.append(record)

    def arrays(self) -> dict[str, np.ndarray]:
        """Stacked arrays: t_s, x, P (steps); upd_t_s, nis, accepted, K (NaN when rejected)."""
        n = self.steps[0][1].shape[0] if self.steps else 3
        out = {
            "t_s": np.array([s[0] for s in self.steps]),
            "x": np.array([s[1] for s in self.steps]).reshape(-1, n),
            "P": np.array([s[2] for s in self.steps]).reshape(-1, n, n),
            "upd_t_s": np.array([u.t_s for u in self.updates]),
            "nis": np.array([u.nis for u in self.updates]),
            "accepted": np.array([u.accepted for u in self.updates], dtype=bool),
        }
        out["K"] = np.array([u.K if u.K is not None else np.full((n, 2), np.nan) for u in self.updates])
        out["K"] = out["K"].reshape(-1, n, 2)
        return out
