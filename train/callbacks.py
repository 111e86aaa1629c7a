"""stable-baselines3 callbacks of ``wheelnav train``: cost Lagrangian, training statistics, validation.

* :class:`LagrangeCallback`: after each rollout, λ <- clip(λ + lr (J_c - d), 0, λ_max), J_c the mean
  safety cost of the episodes that ended in it (the PPO-Lagrangian of Ray et al. 2019, as Schaff &
  Walter 2020 use for residual shared control); λ is pushed to every worker's LagrangeWrapper and kept
  in ``lagrange.json`` for ``--resume``.
* :class:`CriticWarmupCallback`: for the first N env steps of a run only the value net learns (the
  actor and its log std frozen), so a critic fitted to a new reward leads the first policy updates
  (fine-tuning a trained model after a reward change, ``TrainConf.init_from``).
* :class:`StatsCallback`: env steps/s and the rolling success / fall / collision / cost of the episodes.
* :class:`ValidationCallback`: every N steps, deterministic episodes on users *not* trained on (the
  ``heldout`` pool) and fixed seeds, each run to its end (goal, fall, collision or the env's own time
  limit: truncation); the best (``validation.select_by``: mean raw return, or fewest falls + collisions
  then success) is saved as ``best_model.zip``; each round is a row of ``validation.csv``.
"""

from __future__ import annotations

import csv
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


class LagrangeCallback(BaseCallback):
    """Adapts the cost multiplier λ of the workers' LagrangeWrapper (module docstring)."""

    def __init__(self, conf, state_path: Path, resume: bool = False):
        super().__init__()
        self.conf = conf
        self.state_path = Path(state_path)
        self.lam = conf.init if conf.enabled else 0.0
        if resume and self.state_path.is_file():
            self.lam = float(json.loads(self.state_path.read_text())["lambda"])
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
            if self.conf.enabled:
                self.lam = lagrange_update(self.lam, mean, self.conf)
                self.training_env.env_method("set_lambda", self.lam)
            self._costs = []
        self.logger.record("safety/lambda", self.lam)
        self.state_path.write_text(json.dumps({"lambda": self.lam, "steps": int(self.num_timesteps)}))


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

    def _on_training_start(self) -> None:
        self._start = self.model.num_timesteps
        if self.steps > 0:
            self._set(True)
            log.info("critic warm-up: actor frozen for %d env steps", self.steps)

    def _on_rollout_end(self) -> None:
        # the update that follows uses this rollout: critic-only while it ends within the warm-up
        if self._frozen and self.model.num_timesteps - self._start > self.steps:
            self._set(False)
            log.info("critic warm-up over at %d steps: the actor learns", self.model.num_timesteps)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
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
        for key in ("success", "fell", "collided", "episode_cost"):
            vals = [e[key] for e in buf if key in e]
            if vals:
                self.logger.record(f"rollout/{key}", float(np.mean(vals)))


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
