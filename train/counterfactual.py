"""Counterfactual labels for the safety critic: fork the simulator at a state and try every candidate.

The behaviour labels of :mod:`train.safety_critic` say what followed the command a *noisy* rollout drove,
so the critic learns the risk of the behaviour policy: near a curb it rates the stack's own command as
risky because the noisy rollouts often fell there, and the filter then stops a chair the stack would
have driven past safely (the 2026-12-22 filter: 43 episodes ending short without an event against the
stack's 28). Counterfactual labels say instead what each of the filter's candidates would have led to
from that very state.

At a branch point of a rollout the process forks once per candidate
(:func:`policies.safety_filter.candidate_pairs`: a speed scale s and a turn offset dω); the child
drives the candidate, the same (s, dω) applied to each tick's base command, for ``option_s``, then the
base command (the classical stack) until ``horizon_s``, and reports whether a fall or a collision
happened. The parent's episode goes on untouched. ``os.fork`` copies the whole simulation (the pybullet
DIRECT world, the estimator, the user model, every random generator), so nothing has to be saved or
restored and a branch is exactly what the simulator would have done (POSIX only).

Branch points: the steps where a proposal critic (a previous ``safety_filter.npz``) rates the base command
above ``branch_risk``, the states where a filter would act, at most one every ``min_gap_steps``; and one
every ``every_steps`` steps for coverage.
"""

from __future__ import annotations

import math
import os
import pickle
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from classic.errors import ConfigError, WheelnavError
from policies.contract import OBS_SIZE
from policies.safety_filter import (
    CONTROL_DT_S,
    SafetyFilterModel,
    base_command,
    candidate_commands,
    choose_index,
    mlp_risk,
    residual_for,
)


@dataclass(frozen=True)
class BranchConf:
    """Where to branch and what a branch drives (SI units)."""

    proposal: str
    """A ``safety_filter.npz`` whose critic picks the branch points (and whose candidates are tried)."""
    branch_risk: float = 0.5
    """Branch where the proposal rates the base command above this (its filter's threshold: where it acts)."""
    min_gap_steps: int = 5
    every_steps: int = 200
    option_s: float = 0.5
    """How long a branch drives its candidate before handing back to the stack."""
    horizon_s: float = 2.0
    """How long a branch is watched for a fall or a collision (from the branch point)."""
    at_steps: tuple[tuple[int, int, tuple[int, ...]], ...] = ()
    """(episode index, its length, steps): explicit branch points in the episodes of a previous collection
    of the same plan, replayed (:func:`pre_event_steps`); when given, only these episodes run and the
    proposal's critic picks nothing."""

    def __post_init__(self) -> None:
        if not 0.0 < self.option_s <= self.horizon_s:
            raise ConfigError("BranchConf: 0 < option_s <= horizon_s")
        if self.min_gap_steps < 1 or self.every_steps < 1:
            raise ConfigError("BranchConf: min_gap_steps and every_steps >= 1")

    @property
    def option_steps(self) -> int:
        return max(1, round(self.option_s / CONTROL_DT_S))

    @property
    def horizon_steps(self) -> int:
        return max(1, round(self.horizon_s / CONTROL_DT_S))


def drive_candidate(env, obs: np.ndarray, model: SafetyFilterModel, k: int, option_steps: int,
                    horizon_steps: int) -> bool:
    """Drive ``env`` from ``obs``: the filter's candidate ``k`` (0: the base command,
    :func:`policies.safety_filter.candidate_commands`) for ``option_steps``, then the base; True when a
    fall or collision happens within ``horizon_steps``. Changes ``env``: run it in a fork."""
    c = model.contract
    for t in range(horizon_steps):
        if t < option_steps:
            base, vb, wb = base_command(obs, c)
            v, w = candidate_commands(vb, wb, model.pairs, c.omega_max_rad_s)
            delta = residual_for(base, float(v[k]) - vb, float(w[k]) - wb, c)
        else:
            delta = np.zeros(3, np.float32)
        obs, _, terminated, truncated, info = env.step(delta)
        if info["fall"] or info["collision"]:
            return True
        if terminated or truncated:
            return False
    return False


def in_fork(fn):
    """``fn()`` run in a forked child of this process, which the child's work leaves unchanged; its
    result (picklable), or a WheelnavError with the child's traceback."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        code = 0
        try:
            os.close(r)
            payload = b"R" + pickle.dumps(fn())
        except BaseException:  # reported to the parent, which raises
            payload = b"E" + traceback.format_exc().encode()
            code = 1
        try:
            with os.fdopen(w, "wb") as fh:
                fh.write(payload)
        finally:
            os._exit(code)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        data = fh.read()
    os.waitpid(pid, 0)
    if not data.startswith(b"R"):
        trace = data[1:].decode(errors="replace") or "no output"
        raise WheelnavError(f"a counterfactual branch failed: {trace}")
    return pickle.loads(data[1:])


def branch_outcomes(env, obs: np.ndarray, model: SafetyFilterModel,
                    conf: BranchConf) -> tuple[np.ndarray, np.ndarray]:
    """(x (C, OBS_SIZE + 2) float32, hit (C,) bool) of every candidate at the current state of ``env``,
    whose observation is ``obs``: the critic's input for the candidate's command now, and whether its
    branch fell or collided."""
    if not hasattr(os, "fork"):
        raise ConfigError("counterfactual labels fork the simulator: POSIX only")
    c = model.contract
    _, vb, wb = base_command(obs, c)
    v, w = candidate_commands(vb, wb, model.pairs, c.omega_max_rad_s)
    x = np.concatenate([np.repeat(np.asarray(obs, np.float32)[None], len(v), axis=0),
                        np.stack([v / c.v_full_m_s, w / c.omega_full_rad_s], axis=1)], axis=1)
    hits = [in_fork(lambda k=k: drive_candidate(env, obs, model, k, conf.option_steps, conf.horizon_steps))
            for k in range(len(v))]
    return x.astype(np.float32), np.asarray(hits, bool)


class Brancher:
    """Decides the branch points of one rollout and labels them (module docstring)."""

    def __init__(self, conf: BranchConf):
        self.conf = conf
        self.model = SafetyFilterModel(Path(conf.proposal))
        self.last = -math.inf
        self.at = {k: frozenset(steps) for k, _, steps in conf.at_steps}
        self.episode: int | None = None

    def reset(self, episode: int | None = None) -> None:
        self.last = -math.inf
        self.episode = episode

    def wants(self, obs: np.ndarray, step: int) -> bool:
        if self.at:
            return step in self.at.get(self.episode, ())
        if step - self.last < self.conf.min_gap_steps:
            return False
        if step % self.conf.every_steps == 0:
            return True
        _, vb, wb = self.model.base_command(obs)
        return float(self.model.risk(obs, vb, wb)[0]) > self.conf.branch_risk

    def __call__(self, env, obs: np.ndarray, step: int):
        """(x, hit) of the candidates at this step, or None when it is not a branch point."""
        if not self.wants(obs, step):
            return None
        self.last = step
        return branch_outcomes(env, obs, self.model, self.conf)


def pre_event_steps(rollouts: list[dict], window_s: float = 3.0, stride: int = 2,
                    shield: bool | None = None) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
    """:attr:`BranchConf.at_steps` for the last ``window_s`` before the first fall or collision of each
    episode of ``rollouts`` (every ``stride``-th step, the event's own step excluded); only the episodes
    with that ``shield`` setting when it is given."""
    window = max(1, round(window_s / CONTROL_DT_S))
    out = []
    for r in rollouts:
        hits = np.flatnonzero(r["event"])
        if len(hits) == 0 or (shield is not None and r["shield"] != shield):
            continue
        first = int(hits[0])
        steps = tuple(range(first - 1, max(-1, first - 1 - window), -stride))[::-1]
        out.append((int(r["index"]), len(r["event"]), steps))
    return tuple(out)


def branch_points(x: np.ndarray) -> list[slice]:
    """The consecutive rows of each branch point in counterfactual rows ``x`` (they share the observation;
    the first row is the base command)."""
    obs = x[:, :OBS_SIZE]
    starts = [0, *(np.flatnonzero(np.any(obs[1:] != obs[:-1], axis=1)) + 1).tolist()]
    return [slice(a, b) for a, b in zip(starts, [*starts[1:], len(x)], strict=True)]


def decision_metrics(layers, x: np.ndarray, y: np.ndarray, threshold: float) -> dict:
    """What a filter with this critic would have done at the branch points of ``x`` / ``y``: how often it
    acted, how often it acted where the stack's own command was safe, and how often the stack's command
    (``base_hits``) and the filter's choice (``chosen_hits``) were followed by a fall or collision."""
    risk = mlp_risk(layers, x)
    n = acted = false_alarm = base_hits = chosen_hits = avoidable = 0
    for sl in branch_points(x):
        k = choose_index(risk[sl], x[sl, -2:], threshold)
        hit = y[sl]
        n += 1
        acted += k != 0
        false_alarm += k != 0 and not hit[0]
        base_hits += bool(hit[0])
        chosen_hits += bool(hit[k])
        avoidable += bool(hit[0] and not hit.all())
    return {"branch_points": n, "acted": acted, "acted_on_safe_base": false_alarm, "base_hits": base_hits,
            "chosen_hits": chosen_hits, "avoidable_hits": avoidable}


def cf_holdout_metrics(layers, x: np.ndarray, y: np.ndarray, thresholds) -> dict:
    """Held-out counterfactual rows ``x`` / ``y``: their ROC AUC and, at each threshold, the filter's
    decisions at their branch points (:func:`decision_metrics`); {} when there are none."""
    if len(y) == 0:
        return {}
    from train.safety_critic import roc_auc  # train.safety_critic imports this module

    return {"cf_holdout_rows": len(y), "cf_holdout_positive": int(y.sum()),
            "cf_holdout_auc": roc_auc(y, mlp_risk(layers, x)),
            "cf_decisions": {str(t): decision_metrics(layers, x, y, t) for t in thresholds}}


__all__ = ["BranchConf", "Brancher", "branch_outcomes", "branch_points",
           "cf_holdout_metrics", "decision_metrics", "drive_candidate", "in_fork", "pre_event_steps"]
