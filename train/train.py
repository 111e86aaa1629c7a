"""Residual PPO on SharedControl-v0: domain-randomised envs, cost Lagrangian, validation, checkpoints.

``train(conf, out_dir, resume=False)`` (``wheelnav train``) trains a stable-baselines3 PPO on
:class:`policies.residual.ResidualActionWrapper` (the network outputs the correction to a base
arbitration, ``residual_base``: the classical switch, a fixed blend, or the classical command through the
action; its last layer is zero-initialised so the untrained policy *is* that base, Silver et al. 2018) on
``n_envs`` envs: the first in this process, the others in SubprocVecEnv workers
(:class:`train.local_first_vec_env.LocalFirstVecEnv`). Every saved model records
the residual bounds and base it was trained under (:data:`policies.residual.SPEC_KEY`).

Every episode of every worker draws (seeded by the worker's Generator, :class:`RandomisedEnv`): a
scenario (city blocks and the four thesis tests, weights in the config), a user from the ``train`` pool
(``wheelenv.users.sample_user``; the ``heldout`` pool is kept for validation and evaluation), a GPS error
preset, and the chair's mass, wheel torque and frictions. The safety cost (``info["cost"]``) enters the
reward through a Lagrange multiplier adapted to a per-episode cost budget (:mod:`train.callbacks`).

``out_dir`` gets (as rl-baselines3-zoo): ``config.yaml`` (the exact TrainConf), ``versions.yaml``
(python and package versions, git commit, command line, ``last_line``: whether the chair's
supervisor and limiter were in the loop, wheelenv.last_line), ``train.log``-able stdout, ``progress.csv``
(SB3 logger; TensorBoard too when it is installed), ``checkpoints/``, ``best_model.zip`` (validation),
``final_model.zip`` and ``validation.csv``; a resumed run keeps each earlier part's logs in
``parts/<k>/`` (:mod:`train.run_logs`).

Over 500 lines on purpose: the training recipe (its configs, the randomised env, the PPO-Lagrangian loop,
provenance) read as one procedure.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import logging
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from classic.config import from_mapping, load_yaml, to_mapping
from classic.errors import ConfigError
from policies.residual import BASES, SPEC_KEY, ResidualConf, action_spec
from train.failure_starts import FailureStartConf, FailureStartWrapper, load_starts, prepare_starts
from train.run_logs import archive_logs

log = logging.getLogger(__name__)

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "residual_ppo.yaml"


# ------------------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class RandomisationConf:
    """Per-episode domain randomisation (uniform ranges; weights need not sum to 1)."""

    scenarios: dict[str, float] = field(
        default_factory=lambda: {
            "city": 0.6,
            "thesis-square": 0.1,
            "thesis-line": 0.1,
            "thesis-corridor": 0.1,
            "thesis-wall": 0.1,
        }
    )
    gps_presets: dict[str, float] = field(
        default_factory=lambda: {"gps18-waas": 0.5, "urban": 0.25, "gps18-nowaas": 0.15, "rtk": 0.1}
    )
    user_pool: str | tuple[Any, ...] = "train"
    """``train`` / ``heldout`` (a random user of that pool per episode), a preset name, a users YAML file
    or a list of entries as in one (preset names or mappings of UserConf fields; one drawn per episode)."""
    mass_kg: tuple[float, float] = (100.0, 140.0)
    wheel_torque_nm: tuple[float, float] = (34.0, 46.0)
    wheel_friction: tuple[float, float] = (0.7, 1.0)
    castor_friction: tuple[float, float] = (0.03, 0.08)
    start_lateral_m: float = 0.2
    start_heading_rad: float = 0.15

    def users(self):
        """The env's ``user`` argument: a pool or preset name, or a tuple of users."""
        from wheelenv.users import user_entry, users_from_file

        pool = self.user_pool
        if isinstance(pool, str) and pool.lower().endswith((".yaml", ".yml")):
            return users_from_file(pool)
        if isinstance(pool, str):
            user_entry(pool, "RandomisationConf.user_pool")
            return pool
        if not pool:
            raise ConfigError("RandomisationConf.user_pool: an empty list")
        return tuple(user_entry(e, f"RandomisationConf.user_pool[{i}]") for i, e in enumerate(pool))

    def __post_init__(self) -> None:
        for name in ("scenarios", "gps_presets"):
            d = getattr(self, name)
            if not d or any(not w >= 0.0 for w in d.values()) or not sum(d.values()) > 0.0:
                raise ConfigError(f"RandomisationConf.{name}: non-negative weights, not all zero")
        self.users()  # fail now on a bad pool, file or entry
        for name in ("mass_kg", "wheel_torque_nm", "wheel_friction", "castor_friction"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ConfigError(f"RandomisationConf.{name}: need 0 <= low <= high, got {(lo, hi)}")


@dataclass(frozen=True)
class PPOConf:
    """stable-baselines3 PPO hyper-parameters (its names)."""

    learning_rate: float = 3e-4
    n_steps: int = 1024
    """Steps per env per rollout."""
    batch_size: int = 256
    n_epochs: int = 5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = 0.03
    net_arch: tuple[int, ...] = (64, 64)
    log_std_init: float = -1.2
    """Initial exploration std exp(-1.2) = 0.3 (in delta units) around the base arbitration."""
    critic_warmup_steps: int = 0
    """Env steps at the start of the run during which only the value net learns (actor frozen); a
    ``--resume`` does not repeat it."""

    def __post_init__(self) -> None:
        if self.critic_warmup_steps < 0:
            raise ConfigError("PPOConf.critic_warmup_steps must be >= 0")


@dataclass(frozen=True)
class LagrangeConf:
    """reward -= λ cost; after each rollout ``plain``: λ <- clip(λ + lr (mean episode cost - cost_limit), 0,
    max); ``pid``: the PID Lagrangian of Stooke et al. 2020 (:class:`train.callbacks.PIDLagrangian`)."""

    enabled: bool = True
    cost_limit: float = 0.05
    """Budget of expected safety cost per episode (1 = a fall or a collision)."""
    init: float = 5.0
    lr: float = 5.0
    max: float = 50.0
    method: Literal["plain", "pid"] = "plain"
    kp: float = 0.0
    """pid: gain on the cost's excess over the budget (its smoothed value)."""
    ki: float = 5.0
    """pid: gain on the integral of the excess (ki alone, kp = kd = 0, is the plain update with lr = ki)."""
    kd: float = 0.0
    """pid: gain on the rise of the smoothed cost since the last rollout (only a rise counts)."""
    ema: float = 0.0
    """pid: smoothing of the cost for the P and D terms (0: none; 0.9: a long memory)."""
    hold_during_warmup: bool = False
    """λ stays at ``init`` while the critic warms up (``ppo.critic_warmup_steps``), as rsa holds it."""

    def __post_init__(self) -> None:
        if self.method not in ("plain", "pid"):
            raise ConfigError(f"LagrangeConf.method must be plain or pid, got {self.method!r}")
        if min(self.kp, self.ki, self.kd, self.lr, self.max) < 0.0 or not 0.0 <= self.ema < 1.0:
            raise ConfigError("LagrangeConf: kp, ki, kd, lr, max must be >= 0 and ema in [0, 1)")


@dataclass(frozen=True)
class ValidationConf:
    """Deterministic episodes on held-out users every ``every_steps`` (0: off); best model kept."""

    every_steps: int = 40_000
    episodes: int = 4
    scenarios: tuple[str, ...] = ("city", "thesis-square")
    users: str = "heldout"
    max_steps: int | None = None
    """Cap on a validation episode's steps; None (default): run it to the env's own end (its time limit
    truncates it; a fixed 1200 steps = 120 s cut every city episode short of its goal)."""
    seed: int = 10_000
    select_by: Literal["return", "safety"] = "return"
    """Which validation round's model is ``best_model.zip``: ``return`` (highest mean raw return) or
    ``safety`` (fewest falls + collisions, then highest success, then return)."""

    def __post_init__(self) -> None:
        if self.select_by not in ("return", "safety"):
            raise ConfigError(f"ValidationConf.select_by must be return or safety, got {self.select_by!r}")


@dataclass(frozen=True)
class TrainConf:
    """Everything ``wheelnav train`` does (train/configs/residual_ppo.yaml)."""

    total_steps: int = 300_000
    n_envs: int = 2
    seed: int = 0
    shield: bool = True
    """Train with the classical reflexes on top (the shipped configuration)."""
    residual_base: str = "classical"
    """The arbitration the network corrects (policies.residual BASES): ``classical`` (the stick/navigator
    switch), ``blend`` (α = 0.5) or ``imitate`` (the classical command through the action itself)."""
    cap_speed: bool = False
    """The residual may slow or steer the chair, never drive it faster than its base
    (policies.residual.ResidualConf.cap_speed; recorded in the model's spec)."""
    cap_turn: bool = False
    """The residual turns the chair between the user's and its base's yaw rate, never beyond either
    (policies.residual.ResidualConf.cap_turn; recorded in the model's spec)."""
    w_delta: float = 0.0
    """Trust region toward the base: reward charge w_delta x |delta|² per step on the network's
    correction (policies.residual.ResidualActionWrapper); 0: none."""
    env: dict = field(default_factory=dict)
    """A SharedControlConf mapping (env, shared, reward): the reward weights live here."""
    randomisation: RandomisationConf = field(default_factory=RandomisationConf)
    ppo: PPOConf = field(default_factory=PPOConf)
    lagrange: LagrangeConf = field(default_factory=LagrangeConf)
    validation: ValidationConf = field(default_factory=ValidationConf)
    failure_starts: FailureStartConf = field(default_factory=FailureStartConf)
    """A share of the episodes started shortly before the base's own falls and collisions (train/failure_starts.py)."""
    checkpoint_every_steps: int = 50_000
    progress_bar: bool = True
    init_from: str | None = None
    """A trained model (.zip) whose weights start this run: fine-tuning, same observation and action
    spaces (its optimiser state too; the schedule and λ start afresh). None: the zero-residual start."""

    def __post_init__(self) -> None:
        if self.total_steps < 1 or self.n_envs < 1:
            raise ConfigError("TrainConf: total_steps and n_envs must be >= 1")
        if self.residual_base not in BASES:
            raise ConfigError(f"TrainConf.residual_base must be one of {', '.join(BASES)}")
        if not self.w_delta >= 0.0:
            raise ConfigError(f"TrainConf.w_delta must be >= 0, got {self.w_delta!r}")


def load_conf(path: str | Path | None = None, **overrides) -> TrainConf:
    """The TrainConf of a YAML file (default: the shipped config), with top-level overrides."""
    conf = load_yaml(TrainConf, path or DEFAULT_CONFIG)
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return dataclasses.replace(conf, **overrides) if overrides else conf


# ------------------------------------------------------------------------------------------ the env
def _pick(rng: np.random.Generator, weights: dict[str, float]) -> str:
    names = sorted(weights)
    w = np.array([weights[n] for n in names], float)
    return names[int(rng.choice(len(names), p=w / w.sum()))]


class RandomisedEnv(gym.Env):
    """SharedControl-v0 (residual action space) with a new scenario, GPS preset and chair every episode.

    One :class:`wheelenv.shared_control.SharedControlEnv` per scenario is built on first use and kept;
    each reset passes the episode's GPS preset and chair parameters as SidewalkEnv reset options
    (``options={"chair": ChairConf, "gps_preset": name}``, through the wrappers). The user is drawn by
    the env itself from ``user_pool``. ``info["cost"]`` passes through; at the episode end
    ``info["episode_cost"]``, ``success``, ``fell``, ``collided`` are added.
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, conf: TrainConf, seed: int, users: str | None = None, scenarios: dict[str, float] | None = None):
        from policies.residual import DELTA_SPACE

        self.tconf = conf
        self.rand = conf.randomisation
        self.users = users or self.rand.users()
        self.scenarios = scenarios or self.rand.scenarios
        self.rng = np.random.default_rng(seed)
        self._envs: dict[str, gym.Env] = {}
        self.current: gym.Env | None = None
        first = self._env(sorted(self.scenarios)[0])
        self.observation_space = first.observation_space
        self.action_space = DELTA_SPACE
        self.episode_cost = 0.0
        """Safety cost so far this episode (what ``info["episode_cost"]`` reports at its end)."""

    def _env(self, scenario: str):
        from policies.residual import ResidualActionWrapper
        from wheelenv.shared_control import SharedControlConf, SharedControlEnv

        if scenario not in self._envs:
            sc = from_mapping(SharedControlConf, self.tconf.env, where="train config env")
            envc = dataclasses.replace(
                sc.env, start_lateral_m=self.rand.start_lateral_m, start_heading_rad=self.rand.start_heading_rad
            )
            sc = dataclasses.replace(sc, env=envc)
            inner = SharedControlEnv(scenario, self.users, conf=sc, shield=self.tconf.shield)
            self._envs[scenario] = ResidualActionWrapper(inner, run_residual(self.tconf), self.tconf.w_delta)
        return self._envs[scenario]

    def _randomise(self, env) -> dict:
        """This episode's reset options of the base SidewalkEnv: chair physics and GPS preset."""
        r, rng = self.rand, self.rng
        chair = dataclasses.replace(
            env.unwrapped.base.conf.chair,
            mass_kg=float(rng.uniform(*r.mass_kg)),
            wheel_torque_nm=float(rng.uniform(*r.wheel_torque_nm)),
            wheel_friction=float(rng.uniform(*r.wheel_friction)),
            castor_friction=float(rng.uniform(*r.castor_friction)),
        )
        return {"chair": chair, "gps_preset": _pick(rng, r.gps_presets)}

    def reset(self, *, seed: int | None = None, options=None):
        """A new episode; ``options`` (SidewalkEnv reset options) override the randomised ones."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        env = self._env(_pick(self.rng, self.scenarios))
        opts = {**self._randomise(env), **(options or {})}
        self.current = env
        self.episode_cost = 0.0
        return env.reset(seed=int(self.rng.integers(0, 2**31 - 1)), options=opts)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.current.step(action)
        self.episode_cost += float(info["cost"])
        if terminated or truncated:
            info["episode_cost"] = self.episode_cost
            info["success"] = float(info["reached_goal"])
            info["fell"], info["collided"] = float(info["fall"]), float(info["collision"])
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        for env in self._envs.values():
            env.close()


class LagrangeWrapper(gym.Wrapper):
    """reward - λ x info["cost"]; λ is set from the trainer (``set_lambda``); the raw reward is kept in
    ``info["reward_raw"]``."""

    def __init__(self, env: gym.Env, lam: float):
        super().__init__(env)
        self.lam = float(lam)

    def set_lambda(self, lam: float) -> None:
        self.lam = float(lam)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["reward_raw"] = reward
        return obs, reward - self.lam * float(info["cost"]), terminated, truncated, info


def make_env(conf: TrainConf, rank: int):
    """The factory of worker ``rank`` (seeded from conf.seed and rank, SeedSequence-spawned)."""
    seed = int(np.random.SeedSequence([conf.seed, rank]).generate_state(1)[0])

    def _init():
        env = RandomisedEnv(conf, seed)
        fs = conf.failure_starts
        if fs.share > 0.0:  # train() has resolved fs.path (train.failure_starts.prepare_starts)
            env = FailureStartWrapper(env, load_starts(fs.path, conf), fs.share, seed)
        lam = conf.lagrange.init if conf.lagrange.enabled else 0.0
        return LagrangeWrapper(env, lam)

    return _init


# ------------------------------------------------------------------------------------------ provenance
PACKAGES = ("numpy", "torch", "stable_baselines3", "gymnasium", "pybullet", "scipy", "onnx", "onnxruntime")


def versions() -> dict:
    """Python, platform, package versions and the git commit (as rl-baselines3-zoo saves them)."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PACKAGES:
        if importlib.util.find_spec(name) is None:
            continue
        try:
            out[name] = version(name.replace("_", "-"))
        except PackageNotFoundError:
            out[name] = getattr(importlib.import_module(name), "__version__", "unknown")
    try:
        root = Path(__file__).resolve().parents[1]
        out["git_commit"] = (
            subprocess.run(
                ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        out["git_commit"] = None
    out["command"] = " ".join(sys.argv)
    return out


def save_provenance(conf: TrainConf, out_dir: Path) -> None:
    import yaml

    out_dir.mkdir(parents=True, exist_ok=True)
    from wheelenv.shared_control import SharedControlConf

    (out_dir / "config.yaml").write_text(yaml.safe_dump(to_mapping(conf), sort_keys=False))
    provenance = versions()
    # whether the chair's last line of defence (wheelenv.last_line) was in the training loop
    provenance["last_line"] = from_mapping(SharedControlConf, conf.env, where="train config env").env.last_line.enabled
    (out_dir / "versions.yaml").write_text(yaml.safe_dump(provenance, sort_keys=False))


def zero_init_action_net(model) -> None:
    """Zero the last layer of the actor (weights and bias): mean delta = 0, the base arbitration."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()


def checkpoint_steps(path: Path) -> int:
    """The step count in a CheckpointCallback file's name (``residual_<steps>_steps.zip``)."""
    return int(path.stem.split("_")[-2])


def latest_checkpoint(out_dir: Path) -> Path | None:
    ckpts = sorted((out_dir / "checkpoints").glob("residual_*_steps.zip"), key=checkpoint_steps)
    return ckpts[-1] if ckpts else None


# ------------------------------------------------------------------------------------------ training
def build_model(conf: TrainConf, vec_env, tensorboard_dir: str | None):
    import torch
    from stable_baselines3 import PPO

    p = conf.ppo
    policy_kwargs = {
        "net_arch": {"pi": list(p.net_arch), "vf": list(p.net_arch)},
        "activation_fn": torch.nn.Tanh,
        "log_std_init": p.log_std_init,
        "ortho_init": True,
    }
    model = PPO(
        "MlpPolicy",
        vec_env,
        learning_rate=p.learning_rate,
        n_steps=p.n_steps,
        batch_size=p.batch_size,
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_range,
        ent_coef=p.ent_coef,
        vf_coef=p.vf_coef,
        max_grad_norm=p.max_grad_norm,
        target_kl=p.target_kl,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_dir,
        seed=conf.seed,
        device="cpu",
        verbose=0,
    )
    zero_init_action_net(model)
    setattr(model, SPEC_KEY, action_spec(run_contract(conf), run_residual(conf)))  # in every zip of the run
    return model


def run_contract(conf: TrainConf):
    """The run's ContractConf as configured (its residual bounds and deadband; the envs fit only the
    stick scale and chair limits to themselves)."""
    from wheelenv.shared_control import SharedControlConf

    return from_mapping(SharedControlConf, conf.env, where="train config env").shared.contract


def run_residual(conf: TrainConf) -> ResidualConf:
    """The base arbitration the run's residual corrects."""
    return ResidualConf(
        base=conf.residual_base, deadband=run_contract(conf).deadband, cap_speed=conf.cap_speed, cap_turn=conf.cap_turn
    )


def load_initial_weights(model, path: str | Path) -> None:
    """``TrainConf.init_from``: another run's weights into ``model`` (ConfigError if they do not fit)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"init_from: no such model {path}")
    try:
        model.set_parameters(str(path), exact_match=True, device="cpu")
    except (RuntimeError, ValueError, KeyError) as exc:  # shapes / names of another contract
        raise ConfigError(f"init_from: {path} does not fit this run's spaces ({exc})") from exc
    log.info("weights from %s", path)


def train(
    conf: TrainConf, out_dir: str | Path, resume: bool = False, vec: str = "subproc", ray_address: str | None = None
) -> dict:
    """Train (or resume) as the module docstring says; returns a summary dict. ``vec``: ``subproc``
    (env 0 in this process, the others in spawned SubprocVecEnv workers: train.local_first_vec_env),
    ``dummy`` (all in this process) or ``ray`` (Ray actors:
    train.ray_vec_env, on the cluster at ``ray_address``, else a local Ray of ``n_envs`` CPUs)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from train.callbacks import CriticWarmupCallback, LagrangeCallback, StatsCallback, ValidationCallback

    out = Path(out_dir)
    torch.set_num_threads(1)
    ckpt = latest_checkpoint(out) if resume else None
    if resume and ckpt is None:
        raise ConfigError(f"--resume: no checkpoint in {out / 'checkpoints'}")
    if not resume and (out / "final_model.zip").exists():
        raise ConfigError(f"{out} already holds a trained model; use --resume or another --out")
    conf = prepare_starts(conf, out)  # collects the failure-start set when one is asked for and absent
    if ckpt is not None:  # SB3 reopens progress.csv and the monitor for writing: keep the parts before
        archive_logs(out, checkpoint_steps(ckpt))
    save_provenance(conf, out)
    fns = [make_env(conf, rank) for rank in range(conf.n_envs)]
    if vec == "ray":
        from train.ray_backend import init_ray
        from train.ray_vec_env import RayVecEnv

        init_ray(ray_address, num_cpus=None if ray_address else conf.n_envs)
        vec_env = RayVecEnv(fns)
    elif vec == "subproc" and conf.n_envs > 1:
        from train.local_first_vec_env import LocalFirstVecEnv

        vec_env = LocalFirstVecEnv(fns, start_method="spawn")
    else:
        vec_env = DummyVecEnv(fns)
    keys = ("episode_cost", "success", "fell", "collided")
    if conf.failure_starts.share > 0.0:  # the monitor and the stats tell failure-start episodes apart
        keys += ("failure_start",)
    vec_env = VecMonitor(vec_env, str(out / "monitor"), info_keywords=keys)
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") is not None else None
    formats = ["stdout", "csv"] + (["tensorboard"] if tb else [])
    try:
        if ckpt is not None:
            model = PPO.load(str(ckpt), env=vec_env, device="cpu")
            log.info("resuming from %s (%d steps)", ckpt, model.num_timesteps)
        else:
            model = build_model(conf, vec_env, tb)
            if conf.init_from:
                load_initial_weights(model, conf.init_from)
        model.set_logger(configure(str(out), formats))
        warmup = CriticWarmupCallback(conf.ppo.critic_warmup_steps if ckpt is None else 0)
        lam_cb = LagrangeCallback(conf.lagrange, out / "lagrange.json", resume=ckpt is not None, warmup=warmup)
        callbacks = [
            warmup,
            StatsCallback(),
            lam_cb,
            CheckpointCallback(
                max(conf.checkpoint_every_steps // conf.n_envs, 1), str(out / "checkpoints"), name_prefix="residual"
            ),
        ]
        if conf.validation.every_steps > 0:
            every = max(conf.validation.every_steps // conf.n_envs, 1)
            callbacks.append(ValidationCallback(conf, out, every))
        t0 = time.perf_counter()
        steps0 = model.num_timesteps
        remaining = conf.total_steps - steps0
        if remaining > 0:
            model.learn(
                remaining,
                callback=CallbackList(callbacks),
                reset_num_timesteps=ckpt is None,
                progress_bar=conf.progress_bar and _has_rich(),
            )
        wall = time.perf_counter() - t0
        model.save(str(out / "final_model.zip"))
        summary = {
            "steps": int(model.num_timesteps),
            "wall_time_s": round(wall, 1),
            "steps_per_s": round((model.num_timesteps - steps0) / wall, 1) if wall > 0 else None,
            "lambda": lam_cb.lam,
            "out": str(out),
        }
        import json

        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary
    finally:
        vec_env.close()


def _has_rich() -> bool:
    return importlib.util.find_spec("rich") is not None and importlib.util.find_spec("tqdm") is not None


__all__ = [
    "DEFAULT_CONFIG",
    "LagrangeConf",
    "LagrangeWrapper",
    "PPOConf",
    "RandomisationConf",
    "RandomisedEnv",
    "TrainConf",
    "ValidationConf",
    "build_model",
    "latest_checkpoint",
    "load_conf",
    "load_initial_weights",
    "make_env",
    "save_provenance",
    "train",
    "versions",
    "zero_init_action_net",
]
