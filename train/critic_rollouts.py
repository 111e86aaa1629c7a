"""The safety critic's rollouts (:mod:`train.safety_critic`, step 1): SharedControl-v0 episodes drawn as
``wheelnav train`` draws them, under the ``imitate`` base plus exploration noise, collected in worker
processes with a resumable checkpoint, and their ``.npz`` file.

Each rollout keeps, per step, the observation, the command the chair executed (after the shield: the
critic judges what was driven, scaled by the stick's full speed and yaw rate) and whether a fall or
collision happened; with a :class:`train.counterfactual.Brancher` also the counterfactual rows of its
branch points.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import multiprocessing as mp
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from classic.errors import ConfigError, WheelnavError
from policies.contract import OBS_SIZE
from policies.safety_filter import CONTROL_DT_S, FILTER_RESIDUAL, WIDE
from train.counterfactual import Brancher

if TYPE_CHECKING:
    from train.safety_critic import CriticConf

log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------------------ rollouts
_ENVS: dict = {}


def _train_conf(shield: bool):
    from train.train import load_conf

    bounds = {"dv_max_m_s": WIDE.dv_max_m_s, "domega_max_rad_s": WIDE.domega_max_rad_s}
    wide = {"shared": {"contract": bounds}}
    return dataclasses.replace(load_conf(), shield=shield, residual_base=FILTER_RESIDUAL.base,
                               cap_speed=FILTER_RESIDUAL.cap_speed, w_delta=0.0, env=wide)


def _env(shield: bool):
    from train.train import RandomisedEnv

    if shield not in _ENVS:
        _ENVS[shield] = RandomisedEnv(_train_conf(shield), seed=0)
    return _ENVS[shield]


def episode_plan(conf: CriticConf) -> list[tuple[int, int, float, bool]]:
    """(index, env seed, noise std, shield) of every rollout, drawn from ``conf.seed``."""
    rng = np.random.default_rng([conf.seed, 7])
    plan = []
    for k in range(conf.episodes):
        noise = float(conf.noise_levels[int(rng.integers(len(conf.noise_levels)))])
        plan.append((k, int(rng.integers(0, 2**31 - 1)), noise, bool(rng.random() < conf.shield_share)))
    return plan


def rollout(job: tuple[int, int, float, bool], conf: CriticConf, brancher=None) -> dict:
    """One episode: ``x`` (T, OBS_SIZE + 2) float32, ``event`` (T,) bool, ``truncated``, its summary.

    With a ``brancher`` (:class:`train.counterfactual.Brancher`) the counterfactual labels of its branch
    points too: ``branch_x`` (B, OBS_SIZE + 2) and ``branch_y`` (B,); the episode itself is the same."""
    k, seed, noise, shield = job
    env = _env(shield)
    if brancher is not None:
        brancher.reset(k)
    bxs, bys = [], []
    rng = np.random.default_rng([conf.seed, k, 11])
    rho = math.exp(-CONTROL_DT_S / conf.noise_tau_s)
    obs, _ = env.reset(seed=seed)
    contract = env.current.unwrapped.core.conf.contract
    n = np.zeros(2)
    xs, events = [], []
    truncated = terminated = False
    steps = 0
    info: dict = {}
    while not (terminated or truncated):
        n = rho * n + math.sqrt(1.0 - rho * rho) * noise * rng.standard_normal(2)
        delta = np.array([0.0, n[0], n[1]], np.float32)
        prev = obs
        if brancher is not None and (got := brancher(env, obs, steps)) is not None:
            bxs.append(got[0])
            bys.append(got[1])
        obs, _, terminated, truncated, info = env.step(delta)
        v, w = info["command_v_m_s"], info["command_omega_rad_s"]
        xs.append(np.concatenate([prev, [v / contract.v_full_m_s, w / contract.omega_full_rad_s]]))
        events.append(bool(info["fall"] or info["collision"]))
        steps += 1
        if conf.max_steps is not None and steps >= conf.max_steps and not terminated:
            truncated = True
    width = OBS_SIZE + 2
    return {"index": k, "seed": seed, "x": np.asarray(xs, np.float32), "event": np.asarray(events, bool),
            "branch_x": np.concatenate(bxs) if bxs else np.zeros((0, width), np.float32),
            "branch_y": np.concatenate(bys) if bys else np.zeros(0, bool),
            "truncated": bool(truncated and not terminated), "noise": noise, "shield": shield,
            "events": list(info.get("events", ())), "scenario": info.get("scenario"),
            "user": info.get("user"),
            "stick_full": (contract.v_full_m_s, contract.omega_full_rad_s)}


_BRANCHERS: dict = {}


def _worker(args):
    job, conf, branch = args
    brancher = None
    if branch is not None:
        if branch not in _BRANCHERS:
            _BRANCHERS[branch] = Brancher(branch)
        brancher = _BRANCHERS[branch]
    return rollout(job, conf, brancher)


def collect(conf: CriticConf, progress: bool = True, checkpoint: str | Path | None = None,
            save_every: int = 25, branch=None) -> list[dict]:
    """Every rollout of :func:`episode_plan`, in ``conf.workers`` processes, in plan order; with
    ``branch`` (a :class:`train.counterfactual.BranchConf`) with counterfactual labels.

    With ``checkpoint`` (an ``.npz`` of :func:`save_rollouts`), the rollouts done are saved there every
    ``save_every`` episodes and at the end, and those already in it are not run again: an interrupted
    collection resumes where it stopped. A checkpoint from another plan is a ConfigError."""
    plan = episode_plan(conf)
    out: list[dict] = []
    if checkpoint is not None and Path(checkpoint).is_file():
        out = _matching(load_rollouts(checkpoint), plan, checkpoint)
        log.info("resuming: %d of %d rollouts in %s", len(out), len(plan), checkpoint)
    have = {r["index"] for r in out}
    replay = {k: n for k, n, _ in branch.at_steps} if branch is not None else {}
    jobs = [(job, conf, branch) for job in plan if job[0] not in have and (not replay or job[0] in replay)]
    bar = progress_bar(len(jobs) + len(out), "rollouts", progress)
    bar.update(len(out))
    fresh = 0
    events = sum(int(r["event"].any()) for r in out)
    steps = sum(len(r["event"]) for r in out)
    branches = sum(len(branch_rows(r)[1]) for r in out)

    def done(result: dict) -> None:
        nonlocal fresh, events, steps, branches
        if replay:  # a replayed episode brings its counterfactual rows only: its steps are in its source
            if len(result["event"]) != replay[result["index"]]:
                raise WheelnavError(f"rollout {result['index']} replayed to {len(result['event'])} steps, "
                                    f"not {replay[result['index']]}: not the same plan, or the simulator "
                                    f"changed")
            result = {**result, "x": result["x"][:0], "event": result["event"][:0], "truncated": False}
        out.append(result)
        fresh += 1
        events += int(result["event"].any())
        steps += len(result["event"])
        branches += len(branch_rows(result)[1])
        if checkpoint is not None and fresh % save_every == 0:
            save_rollouts(sorted(out, key=lambda r: r["index"]), checkpoint)
        bar.update(1)
        bar.set_postfix(events=events, steps=steps, **({"branch_rows": branches} if branch else {}))

    try:
        if conf.workers == 1:
            for job in jobs:
                done(_worker(job))
        else:
            if branch is not None:  # the workers fork: no thread pools to copy mid-lock
                for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
                    os.environ.setdefault(var, "1")
            with mp.get_context("spawn").Pool(conf.workers) as pool:
                for result in pool.imap_unordered(_worker, jobs):
                    done(result)
    finally:
        bar.close()
        if checkpoint is not None and out:
            save_rollouts(sorted(out, key=lambda r: r["index"]), checkpoint)
    return sorted(out, key=lambda r: r["index"])


def _matching(saved: list[dict], plan: list[tuple[int, int, float, bool]], path) -> list[dict]:
    by_index = {k: (seed, noise, shield) for k, seed, noise, shield in plan}
    for r in saved:
        if by_index.get(r["index"]) != (r["seed"], r["noise"], r["shield"]):
            raise ConfigError(f"{path} holds rollout {r['index']} of another plan (seed, episodes or "
                              f"noise levels differ): choose another --out")
    return saved


def progress_bar(total: int, desc: str, progress: bool):
    """A tqdm bar of ``total`` episodes (disabled when not ``progress``)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", disable=not progress)


# ------------------------------------------------------------------------------------------ the file
def save_rollouts(rollouts: list[dict], path: str | Path) -> Path:
    """The rollouts as one ``.npz`` (x, event, and per episode: length, index, env seed, truncated, noise,
    shield, the stick's full scale), written whole to a temporary file and then renamed."""
    lengths = np.array([len(r["event"]) for r in rollouts], np.int64)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, x=np.concatenate([r["x"] for r in rollouts]),
                            event=np.concatenate([r["event"] for r in rollouts]), lengths=lengths,
                            index=np.array([r["index"] for r in rollouts]),
                            seed=np.array([r["seed"] for r in rollouts], np.int64),
                            truncated=np.array([r["truncated"] for r in rollouts]),
                            noise=np.array([r["noise"] for r in rollouts]),
                            shield=np.array([r["shield"] for r in rollouts]),
                            stick_full=np.array([r["stick_full"] for r in rollouts], float),
                            branch_x=np.concatenate([branch_rows(r)[0] for r in rollouts]),
                            branch_y=np.concatenate([branch_rows(r)[1] for r in rollouts]),
                            branch_lengths=np.array([len(branch_rows(r)[1]) for r in rollouts], np.int64))
    os.replace(tmp, p)
    return p


def branch_rows(r: dict) -> tuple[np.ndarray, np.ndarray]:
    """A rollout's counterfactual rows (empty when it has none)."""
    return (r.get("branch_x", np.zeros((0, OBS_SIZE + 2), np.float32)),
            r.get("branch_y", np.zeros(0, bool)))


def load_rollouts(path: str | Path) -> list[dict]:
    """What :func:`save_rollouts` wrote (each array of the file read once: an ``NpzFile`` decompresses an
    array again on every access)."""
    try:
        with np.load(path, allow_pickle=False) as d:
            a = {name: d[name] for name in d.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the rollouts {path}: {exc}") from exc
    try:
        bounds = np.concatenate([[0], np.cumsum(a["lengths"])])
        n = len(a["lengths"])
        seeds = a.get("seed", np.full(n, -1))  # files before the seed was kept
        blen = a.get("branch_lengths", np.zeros(n, np.int64))  # files before counterfactual rows
        bx = a.get("branch_x", np.zeros((0, OBS_SIZE + 2), np.float32))
        by = a.get("branch_y", np.zeros(0, bool))
        bb = np.concatenate([[0], np.cumsum(blen)])
        return [{"index": int(a["index"][k]), "seed": int(seeds[k]), "x": a["x"][lo:hi],
                 "event": a["event"][lo:hi], "truncated": bool(a["truncated"][k]),
                 "noise": float(a["noise"][k]), "shield": bool(a["shield"][k]),
                 "stick_full": tuple(float(v) for v in a["stick_full"][k]),
                 "branch_x": bx[bb[k]:bb[k + 1]], "branch_y": by[bb[k]:bb[k + 1]]}
                for k, (lo, hi) in enumerate(itertools.pairwise(bounds))]
    except (KeyError, IndexError) as exc:
        raise ConfigError(f"{path}: not a rollouts file ({exc})") from exc


def merge_rollouts(rollouts: list[dict], extra: list[dict]) -> list[dict]:
    """``rollouts`` and ``extra``, the latter's episodes numbered after the former's, except that an
    episode of the same env seed (a replay, :attr:`train.counterfactual.BranchConf.at_steps`) takes its
    twin's number: the holdout draws whole episodes, and a replay must fall on its source's side."""
    twin = {r["seed"]: r["index"] for r in rollouts if r["seed"] >= 0}
    first = 1 + max((r["index"] for r in rollouts), default=-1)
    out = list(rollouts)
    for k, r in enumerate(extra):
        out.append({**r, "index": twin.get(r["seed"], first + k) if r["seed"] >= 0 else first + k})
    return out

__all__ = ["branch_rows", "collect", "episode_plan", "load_rollouts", "merge_rollouts", "progress_bar",
           "rollout", "save_rollouts"]
