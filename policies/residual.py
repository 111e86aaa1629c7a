"""The learned residual shared-control policy: a small network's correction on top of a base arbitration.

Residual policy learning (Silver et al. 2018, "Residual Policy Learning"; Johannink et al. 2019): the
network does not output the contract's action itself but a correction ``delta`` to a fixed base
controller's action, so that an untrained network (zero-initialised last layer, mean delta = 0)
reproduces the base controller exactly::

    base(obs)  = (a0_base, 0, 0)                      the base arbitration, no residual
    action     = clip(base(obs) + delta, -1, 1)        policies.contract's action: α, Δv, Δω
    delta      in [-2, 2] x [-1, 1] x [-1, 1]          (the full α range is reachable from either end)

Bases (:class:`ResidualConf.base`):

* ``classical`` (default): the thesis' semi-autonomous arbitration (§C.3) - α = 0 while the stick is
  deflected beyond the deadband, α = 1 when it is released (:meth:`policies.classical.ClassicalPolicy.act`).
  With the safety shield on this *is* the classical stack, so the untrained policy is the thesis'
  controller and learning can only start from there.
* ``blend``: a fixed α (``blend_alpha``, 0.5: Dragan & Srinivasa's linear blend).
* ``imitate``: the action nearest to the classical arbitration's command, reflexes included
  (:func:`policies.contract.nearest_action`, preferring the ``classical`` base's α). Under residual
  bounds as wide as the chair's (Δv ±1.0 m/s, Δω ±1.5 rad/s) it executes the classical command itself,
  so the untrained policy is the classical stack *with the shield off too*; the network learns
  corrections to the whole stack, not to the bare stick/navigator switch.

The observation is :data:`policies.contract.OBS_FIELDS` unchanged: the same vector in SharedControl-v0
and on the chair (no ground truth, no user goal). :class:`ResidualPolicy` is the Frame -> Command policy
(``wheelnav sim``/``evaluate``/deploy) and :class:`ResidualActionWrapper` the SharedControl-v0 wrapper
training uses: both call :func:`compose`, so training and execution apply the same arithmetic.

Models (:func:`load_model`): a stable-baselines3 ``.zip`` (torch, imported lazily) or an ``.onnx`` file
(onnxruntime, imported lazily), both mapping the float32 observation (N,) to the deterministic delta (3,).
A model's output means something only under what it was trained with: the residual bounds
(``dv_max_m_s``, ``domega_max_rad_s`` of :class:`policies.contract.ContractConf`) and the base it
corrects (:class:`ResidualConf` ``base``, ``blend_alpha``). Both files carry them (:data:`SPEC_KEY`: an
attribute saved in the SB3 zip, a metadata entry of the ONNX graph) and :class:`ResidualPolicy`
executes the model under its own. A file without the entry predates it and was trained under the
defaults (0.3 m/s, 0.5 rad/s, the classical base).
"""

from __future__ import annotations

import abc
import dataclasses
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from classic.errors import ConfigError
from policies.blend import SharedPolicy
from policies.contract import OBS_SIZE, ContractConf, SharedConf, cap_speed, cap_turn, nearest_action

log = logging.getLogger(__name__)

DELTA_LOW = np.array([-2.0, -1.0, -1.0], np.float32)
DELTA_HIGH = np.array([2.0, 1.0, 1.0], np.float32)
DELTA_SPACE = spaces.Box(DELTA_LOW, DELTA_HIGH, dtype=np.float32)
"""What the network outputs: the correction to the base action."""


BASES = ("classical", "blend", "imitate")


@dataclass(frozen=True)
class ResidualConf:
    """The base arbitration the residual corrects (module docstring)."""

    base: Literal["classical", "blend", "imitate"] = "classical"
    blend_alpha: float = 0.5
    """α of the ``blend`` base (0..1)."""
    deadband: float = 0.05
    """Stick deflection at or below which the ``classical`` base calls it released (as classic.arbitration.arbiter)."""
    cap_speed: bool = False
    """The corrected action executes a speed between 0 and the base's (:func:`policies.contract.cap_speed`):
    the residual may slow or steer the chair, never move it where the base stops or faster than the base."""
    cap_turn: bool = False
    """The corrected action executes a yaw rate between the user's and the base's
    (:func:`policies.contract.cap_turn`): the residual blends the two turns, never invents a third."""

    def __post_init__(self) -> None:
        if self.base not in BASES:
            raise ConfigError(f"ResidualConf.base must be one of {', '.join(BASES)}, got {self.base!r}")
        if not 0.0 <= self.blend_alpha <= 1.0:
            raise ConfigError(f"ResidualConf.blend_alpha must be in [0, 1], got {self.blend_alpha!r}")
        if not 0.0 <= self.deadband < 1.0:
            raise ConfigError(f"ResidualConf.deadband must be in [0, 1), got {self.deadband!r}")


def classical_base_a0(obs: np.ndarray, conf: ResidualConf) -> float:
    """action[0] of the ``classical`` base: -1 (α = 0) with the stick beyond the deadband, else 1."""
    return -1.0 if math.hypot(float(obs[0]), float(obs[1])) > conf.deadband else 1.0


def base_action(obs: np.ndarray, conf: ResidualConf, contract: ContractConf | None = None) -> np.ndarray:
    """The base arbitration's action (float32 (3,)) for an observation (stick = obs[0:2]); the
    ``imitate`` base needs the run's ``contract`` (its bounds and stick scale)."""
    if conf.base == "imitate":
        if contract is None:
            raise ConfigError("the imitate residual base needs the contract (bounds, stick scale)")
        return nearest_action(obs, contract, 0.5 * (classical_base_a0(obs, conf) + 1.0))
    a0 = 2.0 * conf.blend_alpha - 1.0 if conf.base == "blend" else classical_base_a0(obs, conf)
    return np.array([a0, 0.0, 0.0], np.float32)


def compose(obs: np.ndarray, delta, conf: ResidualConf, contract: ContractConf | None = None) -> np.ndarray:
    """The contract action clip(base(obs) + delta, -1, 1) (float32 (3,)); delta clipped to its box first;
    with ``conf.cap_speed``, its speed capped to the base's; with ``conf.cap_turn``, its yaw rate kept
    between the user's and the base's."""
    d = np.asarray(delta, dtype=np.float32).reshape(-1)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise ConfigError(f"residual delta must be 3 finite numbers, got {delta!r}")
    d = np.clip(d, DELTA_LOW, DELTA_HIGH)
    base = base_action(obs, conf, contract)
    action = np.clip(base + d, -1.0, 1.0).astype(np.float32)
    if (conf.cap_speed or conf.cap_turn) and contract is None:
        which = "speed" if conf.cap_speed else "turn"
        raise ConfigError(f"a {which}-capped residual needs the contract (bounds, stick scale)")
    if conf.cap_speed:
        action = cap_speed(obs, action, base, contract)
    if conf.cap_turn:
        action = cap_turn(obs, action, base, contract)
    return action


class ResidualActionWrapper(gym.Wrapper):
    """SharedControl-v0 with the residual's action space: ``step(delta)`` executes compose(obs, delta).

    ``info["action"]`` is the contract action that was executed and ``info["base_action"]`` the base's.

    ``w_delta`` (>= 0) is a trust region toward the base: each step's reward is charged
    ``w_delta x |delta|²`` (delta in its own units, :data:`DELTA_SPACE`, clipped), and
    ``info["reward_terms"]["delta"]`` holds that charge. A correction then has to pay for itself in
    reward or safety cost; a drift that buys nothing is driven back to zero.
    """

    def __init__(self, env: gym.Env, conf: ResidualConf | None = None, w_delta: float = 0.0):
        super().__init__(env)
        if not (math.isfinite(w_delta) and w_delta >= 0.0):
            raise ConfigError(f"ResidualActionWrapper.w_delta must be >= 0, got {w_delta!r}")
        self.conf = conf or ResidualConf()
        self.w_delta = float(w_delta)
        self.contract = env.unwrapped.core.conf.contract
        self.action_space = DELTA_SPACE
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, delta):
        if self._obs is None:
            raise ConfigError("ResidualActionWrapper.reset() must come before step()")
        base = base_action(self._obs, self.conf, self.contract)
        action = compose(self._obs, delta, self.conf, self.contract)
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["action"], info["base_action"] = action, base
        if self.w_delta > 0.0:
            d = np.clip(np.asarray(delta, np.float32).reshape(-1), DELTA_LOW, DELTA_HIGH)
            charge = -self.w_delta * float(np.dot(d, d))
            info["reward_terms"] = {**info["reward_terms"], "delta": charge}
            reward += charge
        self._obs = obs
        return obs, reward, terminated, truncated, info


# ------------------------------------------------------------------------------------------ models
SPEC_KEY = "wheelnav_action_spec"
"""Where a model file keeps what its action means: {"dv_max_m_s": m/s, "domega_max_rad_s": rad/s,
"base": "classical" | "blend" | "imitate", "blend_alpha": 0..1, "cap_speed": bool, "cap_turn": bool}; a
file without "cap_speed" or "cap_turn" was trained without it."""
BOUND_FIELDS = ("dv_max_m_s", "domega_max_rad_s")


def action_bounds(contract: ContractConf) -> dict[str, float]:
    """The residual bounds of a contract."""
    return {name: float(getattr(contract, name)) for name in BOUND_FIELDS}


def action_spec(contract: ContractConf, residual: ResidualConf) -> dict:
    """What a model trained under ``contract`` and ``residual`` outputs, as its file keeps it."""
    return {
        **action_bounds(contract),
        "base": residual.base,
        "blend_alpha": float(residual.blend_alpha),
        "cap_speed": bool(residual.cap_speed),
        "cap_turn": bool(residual.cap_turn),
    }


DEFAULT_SPEC = action_spec(ContractConf(), ResidualConf())
"""The spec of a model file without the entry (trained before it existed)."""


def parse_spec(raw, path) -> dict:
    """A model file's spec entry (a mapping or its JSON text), checked; None -> :data:`DEFAULT_SPEC`."""
    if raw is None:
        return dict(DEFAULT_SPEC)
    try:
        spec = json.loads(raw) if isinstance(raw, str) else dict(raw)
        contract = ContractConf(**{name: float(spec[name]) for name in BOUND_FIELDS})
        caps = {name: spec.get(name, False) for name in ("cap_speed", "cap_turn")}
        for name, cap in caps.items():
            if not isinstance(cap, bool):
                raise ConfigError(f"{name} must be true or false, got {cap!r}")
        residual = ResidualConf(base=spec["base"], blend_alpha=float(spec["blend_alpha"]), **caps)
    except (ValueError, TypeError, KeyError, ConfigError) as exc:
        raise ConfigError(f"{path}: unreadable {SPEC_KEY} entry {raw!r} ({exc})") from exc
    return action_spec(contract, residual)


class ResidualModel(abc.ABC):
    """A trained residual: ``delta(obs) -> (3,)`` float32, deterministic (the policy's mean action).

    ``spec``: what its action means (:func:`action_spec`: the residual bounds and base it was trained
    under).
    """

    path: Path
    backend: str
    spec: dict = DEFAULT_SPEC

    @property
    def bounds(self) -> dict[str, float]:
        """The residual bounds of :attr:`spec` (ContractConf field names)."""
        return {name: self.spec[name] for name in BOUND_FIELDS}

    @abc.abstractmethod
    def delta(self, obs: np.ndarray) -> np.ndarray:
        """The residual action (3,) float32 for one observation."""

    def reset(self) -> None:  # noqa: B027 (an optional hook: only a model with a memory has one)
        """A new episode (nothing to forget: only a model with a memory overrides this)."""

    def deltas(self, obs: np.ndarray) -> np.ndarray:
        """Batch form: (B, N) -> (B, 3)."""
        return np.stack([self.delta(o) for o in np.asarray(obs, np.float32)])


class TorchModel(ResidualModel):
    """An SB3 PPO ``.zip`` on the CPU (torch and SB3 imported here only)."""

    backend = "torch"

    def __init__(self, path: str | Path):
        import torch
        from stable_baselines3 import PPO

        self.path = Path(path)
        torch.set_num_threads(1)
        try:
            self.model = PPO.load(str(self.path), device="cpu")
        except (OSError, ValueError, KeyError, RuntimeError) as exc:
            raise ConfigError(f"cannot load the SB3 model {self.path}: {exc}") from exc
        _check_spaces(self.model.observation_space, self.model.action_space, self.path)
        self.spec = parse_spec(getattr(self.model, SPEC_KEY, None), self.path)
        self._torch = torch

    def deltas(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32).reshape(-1, OBS_SIZE)
        with self._torch.no_grad():
            t = self._torch.as_tensor(obs)
            mean = self.model.policy.get_distribution(t).distribution.mean
        return mean.numpy().astype(np.float32)

    def delta(self, obs: np.ndarray) -> np.ndarray:
        return self.deltas(obs)[0]


class OnnxModel(ResidualModel):
    """An exported ``.onnx`` residual (train.export) run by onnxruntime on the CPU, one thread."""

    backend = "onnx"

    def __init__(self, path: str | Path):
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise ConfigError(f"cannot run {path}: onnxruntime is not installed") from exc
        self.path = Path(path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own untyped errors on a bad file
            raise ConfigError(f"cannot load the ONNX model {self.path}: {exc}") from exc
        inp = self.session.get_inputs()[0]
        if inp.shape[-1] != OBS_SIZE:
            raise ConfigError(f"{self.path}: model takes {inp.shape[-1]} observations, the contract has {OBS_SIZE}")
        self._input = inp.name
        meta = self.session.get_modelmeta().custom_metadata_map
        self.spec = parse_spec(meta.get(SPEC_KEY), self.path)

    def deltas(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32).reshape(-1, OBS_SIZE)
        return self.session.run(None, {self._input: obs})[0].astype(np.float32)

    def delta(self, obs: np.ndarray) -> np.ndarray:
        return self.deltas(obs)[0]


def _check_spaces(obs_space, act_space, path: Path) -> None:
    if getattr(obs_space, "shape", None) != (OBS_SIZE,):
        raise ConfigError(
            f"{path}: observation shape {getattr(obs_space, 'shape', None)} is not the contract's ({OBS_SIZE},)"
        )
    if getattr(act_space, "shape", None) != (3,):
        raise ConfigError(f"{path}: action shape {getattr(act_space, 'shape', None)} is not (3,)")


def load_model(path: str | Path) -> ResidualModel:
    """The model in ``path``: ``.zip`` (SB3, torch) or ``.onnx`` (onnxruntime); any other file is refused."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"no such model file: {p}")
    suffix = p.suffix.lower()
    if suffix == ".zip":
        return TorchModel(p)
    if suffix == ".onnx":
        return OnnxModel(p)
    raise ConfigError(f"model {p}: expected a stable-baselines3 .zip or an .onnx file")


# ------------------------------------------------------------------------------------------ the policy
class ResidualPolicy(SharedPolicy):
    """The learned residual as a Frame -> Command policy (runs :class:`policies.contract.SharedAutonomy`).

    ``model`` may be None: the untrained (zero) residual, i.e. the base arbitration itself. A model runs
    under what it was trained under (``model.spec``: residual bounds and base), whatever ``conf.contract``
    and ``residual`` say.
    """

    name = "learned"

    def __init__(
        self, model: ResidualModel | None, conf: SharedConf | None = None, residual: ResidualConf | None = None
    ):
        conf = conf or SharedConf()
        if model is not None and action_bounds(conf.contract) != model.bounds:
            log.info("%s: residual bounds %s (the model's)", model.path, model.bounds)
            conf = dataclasses.replace(conf, contract=dataclasses.replace(conf.contract, **model.bounds))
        super().__init__(conf)
        self.model = model
        residual = residual or ResidualConf(deadband=conf.contract.deadband)
        if model is not None:
            residual = dataclasses.replace(
                residual,
                base=model.spec["base"],
                blend_alpha=model.spec["blend_alpha"],
                cap_speed=model.spec["cap_speed"],
                cap_turn=model.spec["cap_turn"],
            )
        self.residual = residual

    def reset(self, route, start, t_s: float = 0.0) -> None:
        super().reset(route, start, t_s)
        if self.model is not None:
            self.model.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        delta = self.model.delta(obs) if self.model is not None else np.zeros(3, np.float32)
        return compose(obs, delta, self.residual, self.core.conf.contract)

    def step(self, frame):
        cmd = super().step(frame)
        self._info["residual"] = (self.core.last_blend.dv_m_s, self.core.last_blend.domega_rad_s)
        return cmd

    # what the deploy runtime and its supervisor look for on a controller
    @property
    def estimate(self):
        return self.core.ctl.estimate

    def path_points(self, route) -> np.ndarray:
        return self.core.ctl.path_points(route)

    def describe(self) -> dict[str, Any]:
        m = self.model
        return {
            "model": str(m.path) if m is not None else None,
            "backend": m.backend if m else None,
            "base": self.residual.base,
            "shield": self.core.conf.shield,
        }


__all__ = [
    "BASES",
    "BOUND_FIELDS",
    "DEFAULT_SPEC",
    "DELTA_HIGH",
    "DELTA_LOW",
    "DELTA_SPACE",
    "SPEC_KEY",
    "OnnxModel",
    "ResidualActionWrapper",
    "ResidualConf",
    "ResidualModel",
    "ResidualPolicy",
    "TorchModel",
    "action_bounds",
    "action_spec",
    "base_action",
    "classical_base_a0",
    "compose",
    "load_model",
    "parse_spec",
]
