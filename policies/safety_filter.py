"""A learned safety filter as a residual: the classical command, unless a safety critic says it will fall.

Recovery RL (Thananjeyan et al. 2021) with the safety critic of Srinivasan et al. 2020, reduced to what
a wheelchair needs. The critic ``risk(obs, v, ω)`` is a small network trained by supervision on
simulator rollouts (:mod:`train.safety_critic`): the probability that a fall or a collision follows
within ``horizon_s`` when the chair, in the state the contract's observation describes, executes the
command (v m/s, ω rad/s). On every tick the filter

1. takes the ``imitate`` base's command (the classical stack's, reflexes included:
   :func:`policies.contract.nearest_action`) and its risk;
2. keeps it when the risk is at most ``threshold``: the residual is zero and the chair drives exactly as
   the classical stack would;
3. otherwise tries the candidates ``(s x v, s x ω + dω)`` for s in ``speed_scales`` and dω in
   ``turn_offsets_rad_s`` (s < 1 slows the chair along the same arc, s = 0 with dω = 0 stops it, dω
   steers) and executes the one nearest the base command (in units of full stick) among those at most
   ``threshold``; when none is, the one of least risk.

Every candidate drives no faster than the base and never the other way (the speed cap of
:func:`policies.contract.cap_speed`): the filter can slow the chair, stop it or steer it, never push it.

Optional, in the model's ``meta``: ``history_taus_s`` (the critic also reads :class:`InteractionHistory`,
exponential averages of how the stack and the user have been interacting, over each time constant:
the filter then has a memory, reset with each episode) and ``hold_s`` (once the filter acts it keeps
refusing the base command for this long: a stop that lasts, not one tick).

The model file is an ``.npz`` (numpy only, no torch on the chair): the layers ``w0, b0, w1, b1, ...``
of a tanh MLP on ``[obs, v / v_full, ω / ω_full, history]`` with a sigmoid output, and ``meta``, the
JSON of :data:`META_KEYS` and the optional keys (the filter's settings and the action spec it runs under).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from classic.errors import ConfigError
from policies.contract import OBS_INDEX, OBS_SIZE, ContractConf, blended, decode_action, observed_commands
from policies.residual import ResidualConf, ResidualModel, action_spec, base_action

META_KEYS = ("horizon_s", "threshold", "speed_scales", "turn_offsets_rad_s", "v_full_m_s",
             "omega_full_rad_s", "spec")
NEGATIVE_SECTORS = [OBS_INDEX[f"negative_{k}"] for k in range(7)]
WIDE = ContractConf(dv_max_m_s=1.0, domega_max_rad_s=1.5)
"""The residual bounds the filter runs under: the chair's own (it must be able to stop a full stick)."""
FILTER_RESIDUAL = ResidualConf(base="imitate", cap_speed=True)
CONTROL_DT_S = 0.1
"""The control period (s): one tick of the classical controller and one env step of the simulated chair
(``wheelenv.chair.ChairConf.control_dt_s``, which a test holds equal); the history's averages and the
hold count in ticks of this length."""


class InteractionHistory:
    """Exponential averages (time constants ``taus_s``, s) of seven signals read from successive
    observations: the obstacle and the curb reflex deciding, how far the stack's command is from the stick
    (turn, forward), how much the stack's yaw command and the stick's turn jump from tick to tick, and how
    near the nearest drop ahead is (1 - its normalised distance). 7 x len(taus_s) features in [0, 2]."""

    SIGNALS = 7

    def __init__(self, taus_s):
        self.taus_s = tuple(float(t) for t in taus_s)
        if not all(t > 0.0 for t in self.taus_s):
            raise ConfigError(f"history time constants must be > 0 s, got {list(self.taus_s)}")
        self._gain = np.repeat(np.float32([CONTROL_DT_S / t for t in self.taus_s]), self.SIGNALS)
        self.reset()

    @property
    def size(self) -> int:
        return self.SIGNALS * len(self.taus_s)

    def reset(self) -> None:
        self._avg = np.zeros(self.size, np.float32)
        self._prev: np.ndarray | None = None

    def update(self, obs: np.ndarray) -> np.ndarray:
        """Fold in this tick's observation; the features (float32 (size,)) after it."""
        o = np.asarray(obs, np.float32)
        prev = o if self._prev is None else self._prev
        sig = np.float32([o[OBS_INDEX["reflex_obstacle"]], o[OBS_INDEX["reflex_curb"]],
                          abs(o[OBS_INDEX["stick_turn"]] - o[OBS_INDEX["classical_omega"]]),
                          abs(o[OBS_INDEX["stick_forward"]] - o[OBS_INDEX["classical_v"]]),
                          abs(o[OBS_INDEX["classical_omega"]] - prev[OBS_INDEX["classical_omega"]]),
                          abs(o[OBS_INDEX["stick_turn"]] - prev[OBS_INDEX["stick_turn"]]),
                          1.0 - o[NEGATIVE_SECTORS].min()])
        self._avg = self._avg + self._gain * (np.tile(sig, len(self.taus_s)) - self._avg)
        self._prev = o
        return self._avg.copy()

    def features(self, observations: np.ndarray) -> np.ndarray:
        """The features after each observation of one episode ((T, OBS_SIZE) -> (T, size)), from a reset."""
        self.reset()
        out = np.zeros((len(observations), self.size), np.float32)
        for t, o in enumerate(np.asarray(observations, np.float32)):
            out[t] = self.update(o)
        return out


def mlp_risk(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """The critic's probability (B,) for inputs (B, OBS_SIZE + 2): tanh hidden layers, sigmoid output."""
    h = np.asarray(x, np.float32)
    for w, b in layers[:-1]:
        h = np.tanh(h @ w + b)
    w, b = layers[-1]
    z = (h @ w + b).reshape(-1)
    return 1.0 / (1.0 + np.exp(-np.clip(z, -60.0, 60.0)))


def save_filter(path: str | Path, layers: list[tuple[np.ndarray, np.ndarray]], meta: dict) -> Path:
    """Write a filter model file (module docstring); ``meta`` must hold :data:`META_KEYS`."""
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise ConfigError(f"safety filter meta lacks {', '.join(missing)}")
    arrays = {}
    for k, (w, b) in enumerate(layers):
        arrays[f"w{k}"], arrays[f"b{k}"] = np.asarray(w, np.float32), np.asarray(b, np.float32)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)
    return p


class SafetyFilterModel(ResidualModel):
    """``delta(obs)``: zero while the critic accepts the base command, else the nearest accepted one."""

    backend = "numpy"

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            with np.load(self.path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                n = sum(1 for k in data.files if k.startswith("w"))
                self.layers = [(data[f"w{k}"].astype(np.float32), data[f"b{k}"].astype(np.float32))
                               for k in range(n)]
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError(f"cannot load the safety filter {self.path}: {exc}") from exc
        self._check(meta)
        self.meta = meta
        self.threshold = float(meta["threshold"])
        self.spec = action_spec(WIDE, FILTER_RESIDUAL)
        if meta["spec"] != self.spec:
            raise ConfigError(f"{self.path}: spec {meta['spec']} is not the filter's {self.spec}")
        self.contract = ContractConf(dv_max_m_s=WIDE.dv_max_m_s, domega_max_rad_s=WIDE.domega_max_rad_s,
                                     v_full_m_s=float(meta["v_full_m_s"]),
                                     omega_full_rad_s=float(meta["omega_full_rad_s"]))
        self.pairs = candidate_pairs(meta["speed_scales"], meta["turn_offsets_rad_s"])
        """(s, dω rad/s) of every candidate besides the base command (:func:`candidate_commands`)."""
        taus = meta.get("history_taus_s") or ()
        self.history = InteractionHistory(taus) if taus else None
        """The critic's memory of the episode (None: it reads the observation alone)."""
        self.hold_ticks = round(float(meta.get("hold_s", 0.0)) / CONTROL_DT_S)
        self._check_inputs()
        self.reset()

    def reset(self) -> None:
        """A new episode: the history and the hold start empty (a filter with memory serves one episode
        at a time)."""
        if self.history is not None:
            self.history.reset()
        self._features = np.zeros(self.history.size if self.history else 0, np.float32)
        self._held = 0

    def _check_inputs(self) -> None:
        want = OBS_SIZE + 2 + (self.history.size if self.history else 0)
        if self.layers[0][0].shape[0] != want:
            what = "observation, command" + (", history" if self.history else "")
            raise ConfigError(f"{self.path}: the critic must read {want} inputs ({what}), "
                              f"it reads {self.layers[0][0].shape[0]}")
        if self.hold_ticks < 0:
            raise ConfigError(f"{self.path}: hold_s must be >= 0, got {self.meta.get('hold_s')!r}")

    def _check(self, meta: dict) -> None:
        missing = [k for k in META_KEYS if k not in meta]
        if missing:
            raise ConfigError(f"{self.path}: meta lacks {', '.join(missing)}")
        if not self.layers or self.layers[-1][0].shape[1] != 1:
            raise ConfigError(f"{self.path}: the critic must have one output")
        for (w, b), (w2, _) in zip(self.layers, self.layers[1:], strict=False):
            if w.shape[1] != b.shape[0] or w.shape[1] != w2.shape[0]:
                raise ConfigError(f"{self.path}: layer shapes do not chain")
        if not 0.0 < float(meta["threshold"]) < 1.0:
            raise ConfigError(f"{self.path}: threshold must be in (0, 1), got {meta['threshold']!r}")
        scales = [float(s) for s in meta["speed_scales"]]
        if not scales or not all(0.0 <= s <= 1.0 for s in scales):
            raise ConfigError(f"{self.path}: speed_scales must be in [0, 1], got {scales}")

    def base_command(self, obs: np.ndarray) -> tuple[np.ndarray, float, float]:
        """The base action (float32 (3,)) and the command it executes (v m/s, ω rad/s, before limits)."""
        return base_command(obs, self.contract)

    def risk(self, obs: np.ndarray, v_m_s, omega_rad_s) -> np.ndarray:
        """The critic's probability (B,) of a fall or collision for commands (B,) on one observation."""
        v = np.atleast_1d(np.asarray(v_m_s, np.float32))
        w = np.atleast_1d(np.asarray(omega_rad_s, np.float32))
        c = self.contract
        x = np.concatenate([np.repeat(np.asarray(obs, np.float32)[None, :], len(v), axis=0),
                            (v / c.v_full_m_s)[:, None], (w / c.omega_full_rad_s)[:, None],
                            np.repeat(self._features[None, :], len(v), axis=0)], axis=1)
        return mlp_risk(self.layers, np.clip(x, -2.0, 2.0))

    def choose(self, obs: np.ndarray, vb: float, wb: float) -> tuple[float, float, float]:
        """(v m/s, ω rad/s, risk) the filter executes on ``obs`` whose base command is (vb, wb)
        (:meth:`base_command`; module docstring, steps 1-3; during a hold the base is refused)."""
        c = self.contract
        v, w = candidate_commands(vb, wb, self.pairs, c.omega_max_rad_s)
        p = self.risk(obs, v, w)
        judged = p.copy()
        if self._held > 0:
            judged[0] = 1.0
            self._held -= 1
        k = choose_index(judged, np.stack([v / c.v_full_m_s, w / c.omega_full_rad_s], axis=1), self.threshold)
        if k != 0 and p[0] > self.threshold:
            self._held = self.hold_ticks
        return float(v[k]), float(w[k]), float(p[k])

    def delta(self, obs: np.ndarray) -> np.ndarray:
        """The residual for this tick (the history, if any, first folds in ``obs``)."""
        obs = np.asarray(obs, np.float32)
        if self.history is not None:
            self._features = self.history.update(obs)
        base, vb, wb = self.base_command(obs)
        v, w, _ = self.choose(obs, vb, wb)
        return residual_for(base, v - vb, w - wb, self.contract)


def base_command(obs: np.ndarray, contract: ContractConf) -> tuple[np.ndarray, float, float]:
    """The ``imitate`` base's action (float32 (3,)) on ``obs`` under ``contract`` and the command it
    executes (v m/s, ω rad/s, before the chair's limits): the classical stack's, as near as the action
    allows."""
    base = base_action(obs, FILTER_RESIDUAL, contract)
    v, w = blended(decode_action(base, contract), *observed_commands(obs, contract))
    return base, v, w


def candidate_pairs(speed_scales, turn_offsets_rad_s) -> tuple[tuple[float, float], ...]:
    """(s, dω rad/s) of each scale with each offset, once each, without (1, 0): the base command itself."""
    pairs: list[tuple[float, float]] = []
    for s in speed_scales:
        for t in turn_offsets_rad_s:
            if (float(s), float(t)) not in pairs and (float(s), float(t)) != (1.0, 0.0):
                pairs.append((float(s), float(t)))
    return tuple(pairs)


def candidate_commands(vb: float, wb: float, pairs,
                       omega_max_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω) arrays of the filter's candidates for the base command (vb m/s, wb rad/s): the base first,
    then ``(s x vb, s x wb + dω)`` for each (s, dω) of ``pairs``; ω within ±``omega_max_rad_s``."""
    scale, turn = np.asarray(pairs, np.float32).reshape(-1, 2).T
    v = np.concatenate([[vb], scale * vb])
    w = np.concatenate([[wb], scale * wb + turn])
    return v, np.clip(w, -omega_max_rad_s, omega_max_rad_s)


def choose_index(risk: np.ndarray, commands: np.ndarray, threshold: float) -> int:
    """The filter's rule (module docstring, steps 2-3): which of the candidates (``commands`` (C, 2) in
    full-stick units, the base first) it executes given the critic's ``risk`` (C,) of each."""
    if risk[0] <= threshold:
        return 0
    departure = ((commands - commands[0]) ** 2).sum(axis=1)
    ok = risk <= threshold
    if ok.any():
        return int(np.argmin(np.where(ok, departure, np.inf)))
    return int(np.argmin(risk + 1e-6 * departure))


def residual_for(base: np.ndarray, dv_m_s: float, domega_rad_s: float, contract: ContractConf) -> np.ndarray:
    """The residual (float32 (3,)) that moves the base action's command by (dv m/s, dω rad/s)."""
    action = np.asarray(base, float).copy()
    action[1] = np.clip(action[1] + dv_m_s / contract.dv_max_m_s, -1.0, 1.0)
    action[2] = np.clip(action[2] + domega_rad_s / contract.domega_max_rad_s, -1.0, 1.0)
    return (action - base).astype(np.float32)


__all__ = ["CONTROL_DT_S", "FILTER_RESIDUAL", "META_KEYS", "WIDE", "InteractionHistory", "SafetyFilterModel",
           "base_command", "candidate_commands", "candidate_pairs", "choose_index", "mlp_risk",
           "residual_for", "save_filter"]
