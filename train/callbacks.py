"""stable-baselines3 callbacks of ``wheelnav train``: cost Lagrangian, training statistics, validation.

* :class:`LagrangeCallback`: after each rollout, λ <- clip(λ + lr (J_c - d), 0, λ_max), J_c the mean
  safety cost of the episodes that ended in it (the PPO-Lagrangian of Ray et al. 2019, as Schaff &
  Walter 2020 use for residual shared control); λ is pushed to every worker's LagrangeWrapper and kept
  in ``lagrange.json`` for ``--resume``. ``lagrange.method: pid`` replaces the step by
  :class:`PIDLagrangian` (Stooke, Achiam & Abbeel 2020): the plain update is integral control only,
  which overshoots and oscillates; proportional and derivative terms damp it.
* :class:`CriticWarmupCallback`: for the first N env steps of a run only the value net learns (the
  actor and its log std frozen) and the rollouts act deterministically (the mean action: for the
  zero-initialised residual, the base arbitration itself), so the critic learns the value of the base
  and not of a noisy copy of it before the first policy update, as rsa does (Schaff & Walter 2020,
  cbschaff/rsa ``ResidualPPOActor``: deterministic zero actions and no policy loss before
  ``policy_training_start``). ``lagrange.hold_during_warmup`` also holds λ there (rsa's
  ``lambda_training_start``).
* :class:`StatsCallback`: env steps/s and the rolling success / fall / collision / cost of the episodes
  (with failure starts, of the ordinary and the failure-start episodes apart too).
* :class:`ValidationCallback`: every N steps, deterministic episodes on users *not* trained on (the
  ``heldout`` pool) and fixed seeds, each run to its end (goal, fall, collision or the env's own time
  limit: truncation); the best (``validation.select_by``: mean raw return, or fewest falls + collisions
  then success) is saved as ``best_model.zip``; each round is a row of ``validation.csv``.
"""

from __future__ import annotations

import csv
import functools
import json
import logging
import math
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

log = logging.getLogger(__name__)


def lagrange_update(lam: float, mean_cost: float, conf) -> float:
    """One dual ascent step on λ for the constraint E[episode cost] <= conf.cost_limit."""
    return float(min(max(lam + conf.lr * (mean_cost - conf.cost_limit), 0.0), conf.max))


class PIDLagrangian:
    """λ from a PID controller on the cost's excess over the budget (Stooke et al. 2020, Algorithm 2)::

        Δ = J_c - d                    J_c: the rollout's mean episode cost, d: conf.cost_limit
        I <- clip(I + Δ, 0, max / ki)    (no wind-up past λ_max)
        P = Δ of the smoothed cost     smoothed: c <- ema c + (1 - ema) J_c
        D = max(0, c - c_previous)     only a rising cost pushes λ up
        λ = clip(kp P + ki I + kd D, 0, conf.max)

    With kp = kd = 0 it is the plain update (:func:`lagrange_update`, lr = ki). The integral starts at
    ``init / ki``, so λ starts at ``conf.init`` as the plain multiplier does. ``state`` / ``load`` carry
    I and the smoothed cost across ``--resume``."""

    def __init__(self, conf):
        self.conf = conf
        self.integral = conf.init / conf.ki if conf.ki > 0 else 0.0
        self.smoothed: float | None = None
        self.lam = float(min(max(conf.init, 0.0), conf.max))

    def update(self, mean_cost: float) -> float:
        c = self.conf
        previous = self.smoothed
        self.smoothed = mean_cost if previous is None else c.ema * previous + (1 - c.ema) * mean_cost
        self.integral = max(0.0, self.integral + mean_cost - c.cost_limit)
        if c.ki > 0:  # anti-windup: no integral beyond what λ_max needs, so a saturated λ comes back down
            self.integral = min(self.integral, c.max / c.ki)
        p = self.smoothed - c.cost_limit
        d = 0.0 if previous is None else max(0.0, self.smoothed - previous)
        self.lam = float(min(max(c.kp * p + c.ki * self.integral + c.kd * d, 0.0), c.max))
        return self.lam

    def state(self) -> dict:
        return {"integral": self.integral, "smoothed_cost": self.smoothed}

    def load(self, state: dict, lam: float) -> None:
        self.integral = float(state.get("integral", self.integral))
        self.smoothed = state.get("smoothed_cost")
        self.lam = lam


class LagrangeCallback(BaseCallback):
    """Adapts the cost multiplier λ of the workers' LagrangeWrapper (module docstring)."""

    def __init__(self, conf, state_path: Path, resume: bool = False, warmup=None):
        super().__init__()
        self.conf = conf
        self.warmup = warmup if getattr(conf, "hold_during_warmup", False) else None
        self.state_path = Path(state_path)
        self.lam = conf.init if conf.enabled else 0.0
        self.pid = PIDLagrangian(conf) if conf.enabled and conf.method == "pid" else None
        if resume and self.state_path.is_file():
            saved = json.loads(self.state_path.read_text())
            self.lam = float(saved["lambda"])
            if self.pid is not None:
                self.pid.load(saved.get("pid", {}), self.lam)
        self._costs: list[float] = []

    def _on_training_start(self) -> None:
        self.training_env.env_method("set_lambda", self.lam)

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done and "episode_cost" in info:
                self._costs.append(float(info["episode_cost"]))
        return True

    def _on_rollout_end(self) -> None:
        if self._costs:
            mean = float(np.mean(self._costs))
            self.logger.record("safety/episode_cost", mean)
            if self.conf.enabled and not (self.warmup is not None and self.warmup.frozen):
                self.lam = self.pid.update(mean) if self.pid else lagrange_update(self.lam, mean, self.conf)
                self.training_env.env_method("set_lambda", self.lam)
            self._costs = []
        self.logger.record("safety/lambda", self.lam)
        state = {"lambda": self.lam, "steps": int(self.num_timesteps)}
        if self.pid is not None:
            state["pid"] = self.pid.state()
        self.state_path.write_text(json.dumps(state))


def actor_parameters(policy) -> list:
    """The parameters of an SB3 ActorCriticPolicy that shape its actions: the policy branch of the
    MLP, the action head and the log std (separate pi / vf branches: the critic shares none of them)."""
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]


class CriticWarmupCallback(BaseCallback):
    """Freezes the actor for the first ``steps`` env steps of this run (module docstring)."""

    def __init__(self, steps: int):
        super().__init__()
        self.steps = int(steps)
        self._start = 0
        self._frozen = False

    def _set(self, frozen: bool) -> None:
        for prm in actor_parameters(self.model.policy):
            prm.requires_grad_(not frozen)
        self._frozen = frozen

    def _deterministic(self, on: bool) -> None:
        """Rollouts call ``policy(obs)``, i.e. ``forward(obs, deterministic=False)``: the mean action when on."""
        policy = self.model.policy
        if on:
            policy.forward = functools.partial(type(policy).forward, policy, deterministic=True)
        else:
            policy.__dict__.pop("forward", None)

    @property
    def frozen(self) -> bool:
        """The actor is frozen (the warm-up is on)."""
        return self._frozen

    def _on_training_start(self) -> None:
        self._start = self.model.num_timesteps
        if self.steps > 0:
            self._set(True)
            self._deterministic(True)
            log.info("critic warm-up: actor frozen for %d env steps", self.steps)

    def _on_rollout_start(self) -> None:
        # the rollout that ends the warm-up feeds the first actor update: sampled from the policy, on-policy
        rollout = self.model.n_steps * self.model.n_envs
        if self._frozen and self.model.num_timesteps - self._start + rollout > self.steps:
            self._deterministic(False)

    def _on_rollout_end(self) -> None:
        # the update that follows uses this rollout: critic-only while it ends within the warm-up
        if self._frozen and self.model.num_timesteps - self._start > self.steps:
            self._set(False)
            log.info("critic warm-up over at %d steps: the actor learns", self.model.num_timesteps)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._deterministic(False)
        if self._frozen:
            self._set(False)


class StatsCallback(BaseCallback):
    """Env steps/s and rolling episode outcomes in the SB3 log (``rollout/*``, ``time/*``)."""

    def __init__(self):
        super().__init__()
        self._t0 = time.perf_counter()
        self._n0 = 0

    def _on_training_start(self) -> None:
        self._t0, self._n0 = time.perf_counter(), self.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        dt = time.perf_counter() - self._t0
        if dt > 0:
            self.logger.record("time/env_steps_per_s", (self.num_timesteps - self._n0) / dt)
        buf = list(self.model.ep_info_buffer)
        # with failure starts, also apart: ordinary episodes (``rollout/ordinary_*``) and those started
        # before the base's own events (``rollout/failure_start_*``: how many of those the policy avoids)
        parts = {"": buf}
        if any("failure_start" in e for e in buf):
            parts["ordinary_"] = [e for e in buf if not e.get("failure_start")]
            parts["failure_start_"] = [e for e in buf if e.get("failure_start")]
        for prefix, episodes in parts.items():
            for key in ("success", "fell", "collided", "episode_cost"):
                vals = [e[key] for e in episodes if key in e]
                if vals:
                    self.logger.record(f"rollout/{prefix}{key}", float(np.mean(vals)))
            if prefix:
                self.logger.record(f"rollout/{prefix}episodes", len(episodes))


def episode_step_cap(base) -> int:
    """Steps of a reset SidewalkEnv ``base``'s episode up to its own time limit (where it truncates), + 1.

    The limit is the env's (``EnvConf.time_limit_s``, else the scenario's): a city episode's grows with
    its route, so no fixed cap fits (1200 steps = 120 s cut every city episode short of its goal).
    """
    limit = base.episode_conf.time_limit_s or base.scenario.time_limit_s
    return math.ceil(limit / base.conf.physics.control_dt_s) + 1


def selection_score(res: dict, select_by: str) -> tuple:
    """The validation round's rank (higher is better): its return, or (fewest falls + collisions, then
    success, then return) for ``safety``."""
    if select_by == "safety":
        return (-res["fall_or_collision"], res["success"], res["return"])
    return (res["return"],)


class ValidationCallback(BaseCallback):
    """Deterministic episodes on held-out users every ``every_calls`` steps of the vec env."""

    def __init__(self, conf, out_dir: Path, every_calls: int):
        super().__init__()
        self.tconf = conf
        self.vconf = conf.validation
        self.out_dir = Path(out_dir)
        self.every = every_calls
        self.best: tuple = (-np.inf,)
        self._env = None

    def _make_env(self):
        from train.train import RandomisedEnv

        v = self.vconf
        return RandomisedEnv(self.tconf, v.seed, users=v.users, scenarios={s: 1.0 for s in v.scenarios})

    def run(self) -> dict:
        """The validation episodes with the current policy: mean raw return, cost, outcome rates."""
        if self._env is None:
            self._env = self._make_env()
        v, env = self.vconf, self._env
        rets, costs, succ, bad = [], [], [], []
        lengths, timeouts = [], []
        for i in range(v.episodes):
            obs, _ = env.reset(seed=v.seed + i)
            base = env.current.unwrapped.base
            ret = cost = 0.0
            info: dict = {}
            steps, trunc = 0, False
            for _ in range(v.max_steps or episode_step_cap(base)):
                action, _ = self.model.predict(obs, deterministic=True)
                obs, r, term, trunc, info = env.step(action)
                steps += 1
                ret += r
                cost += float(info["cost"])
                if term or trunc:
                    break
            rets.append(ret)
            costs.append(cost)
            succ.append(float(info.get("reached_goal", False)))
            bad.append(float(info.get("fall", False) or info.get("collision", False)))
            lengths.append(steps * base.conf.physics.control_dt_s)
            timeouts.append(float(trunc))
        return {
            "return": float(np.mean(rets)),
            "cost": float(np.mean(costs)),
            "success": float(np.mean(succ)),
            "fall_or_collision": float(np.mean(bad)),
            "episode_s": float(np.mean(lengths)),
            "timeout": float(np.mean(timeouts)),
        }

    def _on_step(self) -> bool:
        if self.n_calls % self.every != 0:
            return True
        t0 = time.perf_counter()
        res = self.run()
        res["steps"] = int(self.num_timesteps)
        res["wall_s"] = round(time.perf_counter() - t0, 1)
        for k in ("return", "cost", "success", "fall_or_collision"):
            self.logger.record(f"validation/{k}", res[k])
        path = self.out_dir / "validation.csv"
        new = not path.exists()
        with path.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(res))
            if new:
                w.writeheader()
            w.writerow(res)
        score = selection_score(res, self.vconf.select_by)
        if score > self.best:
            self.best = score
            self.model.save(str(self.out_dir / "best_model.zip"))
        log.info("validation at %d steps: %s", self.num_timesteps, res)
        return True

    def _on_training_end(self) -> None:
        if self._env is not None:
            self._env.close()
