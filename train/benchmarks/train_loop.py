"""``wheelnav bench train``: where a second of ``wheelnav train`` goes.

Runs :func:`train.train.train` on a config (default the shipped recipe: ``n_envs`` envs, env 0 in the
main process and the others in workers, :class:`train.local_first_vec_env.LocalFirstVecEnv`) for
``--steps`` env steps, validation and progress bar off, into a temporary directory, with timers this
bench alone puts around the loop's parts (the product code has no timing in it; every wrapped function
is restored afterwards):

* ``steps_per_s``: env steps per second of the training loop (``model.learn``'s wall time, ``loop_s``:
  what ``train()`` reports as its ``steps_per_s``); ``cpu_cores``: the CPU seconds of the main process
  over the loop (env 0's steps included) and of the workers' steps and resets, per second of the loop
  (2.0: both cores of this machine busy all along).
* ``main_ms_per_vec_step``: the main process per vec step (one action for each env), wall and CPU:
  ``forward`` (SB3's ``ActorCriticPolicy.forward``: the batch of observations to actions, values and
  log-probabilities), ``send`` (``step_async``: the actions pickled to the workers), ``wait``
  (``step_wait``: env 0's step here, then until every worker has answered, the answers unpickled),
  ``rest`` (the rest of the rollout loop: rollout buffer, callbacks, VecMonitor; its CPU: the main
  process's CPU over the loop less the timed parts).
* ``ppo_update_s``: the PPO updates' total wall time (``PPO.train``), ``reset_s``: the first reset.
* ``workers``: per env (env 0: the main process's), the wall and CPU ms of a step (``step_ms``,
  ``step_cpu_ms``), of a reset (``reset_ms``: a new episode's world, user and stack; the first use of a
  scenario builds its env), and the CPU in its steps and resets (``cpu_s``).
* ``scenarios``: per scenario of the recipe's mix, the env steps taken, the CPU ms per step (over the
  envs) and the episodes ended.
* ``split``: the loop's wall time in shares: ``env_step`` (the envs' mean step time), ``env_reset``
  (their mean reset time: the other env waits meanwhile), ``ipc_and_imbalance`` (the main process's
  wait beyond the mean env's step and reset: pipes, the slower env, waits for a core), ``forward``,
  ``send``, ``rest``, ``ppo_update``; they sum to 1.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import gymnasium as gym

from classic.errors import ConfigError
from train.benchmarks.shared import _timed

MAIN_PARTS = ("forward", "send", "wait", "reset", "ppo_update")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, metavar="FILE.yaml", help="training config (default: shipped)")
    parser.add_argument("--steps", type=int, default=8192, help="env steps of training (default 8192)")
    parser.add_argument("--seed", type=int, default=None, help="training seed (default: the config's)")


class TimedEnv(gym.Wrapper):
    """An env with its steps and resets timed (wall and CPU); written to ``path`` on close."""

    def __init__(self, env: gym.Env, path: str):
        super().__init__(env)
        self.path = path
        self.stats = {
            "steps": 0,
            "step_s": 0.0,
            "step_cpu_s": 0.0,
            "resets": 0,
            "reset_s": 0.0,
            "reset_cpu_s": 0.0,
            "scenarios": {},
        }

    def step(self, action):
        w, c = time.perf_counter(), time.process_time()
        out = self.env.step(action)
        dw, dc = time.perf_counter() - w, time.process_time() - c
        s = self.stats
        s["steps"] += 1
        s["step_s"] += dw
        s["step_cpu_s"] += dc
        per = s["scenarios"].setdefault(str(out[4].get("scenario")), {"steps": 0, "cpu_s": 0.0, "episodes": 0})
        per["steps"] += 1
        per["cpu_s"] += dc
        per["episodes"] += int(out[2] or out[3])
        return out

    def reset(self, **kwargs):
        w, c = time.perf_counter(), time.process_time()
        out = self.env.reset(**kwargs)
        self.stats["resets"] += 1
        self.stats["reset_s"] += time.perf_counter() - w
        self.stats["reset_cpu_s"] += time.process_time() - c
        return out

    def close(self) -> None:
        Path(self.path).write_text(json.dumps(self.stats))
        super().close()


def _timed_factory(make_env, stats_dir: str):
    """``train.train.make_env`` with every env wrapped in :class:`TimedEnv`."""

    def make(conf, rank):
        inner = make_env(conf, rank)
        path = os.path.join(stats_dir, f"worker{rank}.json")
        return lambda: TimedEnv(inner(), path)

    return make


@contextlib.contextmanager
def _patched(owner, name: str, value):
    saved = vars(owner)[name]
    setattr(owner, name, value)
    try:
        yield
    finally:
        setattr(owner, name, saved)


def measure(args: argparse.Namespace) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

    import train.train as tt
    from train.local_first_vec_env import LocalFirstVecEnv

    if args.steps < 1:
        raise ConfigError("--steps must be >= 1")
    conf = tt.load_conf(args.config, total_steps=args.steps, seed=args.seed)
    if conf.n_envs < 2:  # one env: DummyVecEnv, the env's step inside the main process's parts
        raise ConfigError("bench train times the envs apart from the main process: the config needs n_envs >= 2")
    conf = dataclasses.replace(conf, progress_bar=False, validation=dataclasses.replace(conf.validation, every_steps=0))
    targets = {
        "forward": [(ActorCriticPolicy, "forward")],
        "send": [(LocalFirstVecEnv, "step_async")],
        "wait": [(LocalFirstVecEnv, "step_wait")],
        "reset": [(LocalFirstVecEnv, "reset")],
        "ppo_update": [(PPO, "train")],
    }
    totals: dict[str, int] = defaultdict(int)
    cpu_totals: dict[str, int] = defaultdict(int)
    learn: dict[str, int] = defaultdict(int)
    learn_cpu: dict[str, int] = defaultdict(int)
    with tempfile.TemporaryDirectory(prefix="wheelnav-bench-train-") as tmp:
        stats_dir = os.path.join(tmp, "stats")
        os.mkdir(stats_dir)
        with (
            _patched(tt, "make_env", _timed_factory(tt.make_env, stats_dir)),
            _timed({"learn": [(PPO, "learn")]}, learn, learn_cpu),  # its own timer: the parts nest in it
            _timed(targets, totals, cpu_totals),
            contextlib.redirect_stdout(io.StringIO()),  # the SB3 logger's tables: the run's, not the bench's
        ):
            summary = tt.train(conf, Path(tmp) / "run")
        workers = [json.loads(Path(stats_dir, f"worker{r}.json").read_text()) for r in range(conf.n_envs)]
    return _figures(conf, summary, learn["learn"] / 1e9, totals, cpu_totals, learn_cpu["learn"] / 1e9, workers)


def _figures(
    conf, summary: dict, loop_s: float, totals: dict, cpu_totals: dict, main_cpu_s: float, workers: list[dict]
) -> dict:
    """The bench's result from the raw timings: the loop's wall and the main process's CPU over it (s),
    ns totals of the main process's parts, the workers' stats."""
    vec_steps = max(summary["steps"] // conf.n_envs, 1)
    ms = {k: totals[k] / 1e6 / vec_steps for k in ("forward", "send", "wait")}
    cpu_ms = {k: cpu_totals[k] / 1e6 / vec_steps for k in ("forward", "send", "wait")}
    parts_s = sum(totals[k] for k in MAIN_PARTS) / 1e9
    rest_s = loop_s - parts_s
    ms["rest"] = 1e3 * rest_s / vec_steps
    cpu_ms["rest"] = 1e3 * (main_cpu_s - sum(cpu_totals[k] for k in MAIN_PARTS) / 1e9) / vec_steps
    per_worker = [
        {
            "step_ms": round(1e3 * w["step_s"] / max(w["steps"], 1), 3),
            "step_cpu_ms": round(1e3 * w["step_cpu_s"] / max(w["steps"], 1), 3),
            "resets": w["resets"],
            "reset_ms": round(1e3 * w["reset_s"] / max(w["resets"], 1), 1),
            "cpu_s": round(w["step_cpu_s"] + w["reset_cpu_s"], 2),
        }
        for w in workers
    ]
    scen: dict[str, dict] = defaultdict(lambda: {"steps": 0, "cpu_s": 0.0, "episodes": 0})
    for w in workers:
        for name, s in w["scenarios"].items():
            for k in ("steps", "cpu_s", "episodes"):
                scen[name][k] += s[k]
    scenarios = {
        n: {"steps": s["steps"], "cpu_ms_per_step": round(1e3 * s["cpu_s"] / s["steps"], 3), "episodes": s["episodes"]}
        for n, s in sorted(scen.items())
    }
    step_s = sum(w["step_s"] for w in workers) / len(workers)
    reset_s = sum(w["reset_s"] for w in workers) / len(workers)
    first_reset_s = totals["reset"] / 1e9
    split = {
        "env_step": step_s,
        "env_reset": reset_s,
        "ipc_and_imbalance": totals["wait"] / 1e9 + first_reset_s - step_s - reset_s,
        "forward": totals["forward"] / 1e9,
        "send": totals["send"] / 1e9,
        "rest": rest_s,
        "ppo_update": totals["ppo_update"] / 1e9,
    }
    workers_cpu = sum(w["step_cpu_s"] + w["reset_cpu_s"] for w in workers[1:])  # env 0's: in main_cpu_s
    return {
        "steps": summary["steps"],
        "n_envs": conf.n_envs,
        "loop_s": round(loop_s, 2),
        "steps_per_s": round(summary["steps"] / loop_s, 1) if loop_s > 0 else None,
        "cpu_cores": round((main_cpu_s + workers_cpu) / loop_s, 2) if loop_s > 0 else None,
        "main_ms_per_vec_step": {k: round(v, 3) for k, v in ms.items()},
        "main_cpu_ms_per_vec_step": {k: round(v, 3) for k, v in cpu_ms.items()},
        "ppo_update_s": round(totals["ppo_update"] / 1e9, 2),
        "reset_s": round(first_reset_s, 2),
        "workers": per_worker,
        "scenarios": scenarios,
        "split": {k: round(v / loop_s, 3) for k, v in split.items()} if loop_s > 0 else {},
        "loadavg_1min": round(os.getloadavg()[0], 2),
    }


def format_table(r: dict) -> str:
    m, c = r["main_ms_per_vec_step"], r["main_cpu_ms_per_vec_step"]
    lines = [
        f"wheelnav train, {r['steps']} steps, {r['n_envs']} envs: {r['steps_per_s']} env steps/s "
        f"(loop {r['loop_s']} s, {r['cpu_cores']} cores busy, 1-min load {r['loadavg_1min']})",
        "main process per vec step (ms, wall / CPU): "
        + ", ".join(f"{k} {m[k]:.2f}/{c[k]:.2f}" for k in ("forward", "send", "wait"))
        + f", rest {m['rest']:.2f}/{c['rest']:.2f}; PPO updates {r['ppo_update_s']} s",
    ]
    for i, w in enumerate(r["workers"]):
        lines.append(
            f"env {i}{' (main)' if i == 0 else ''}: step {w['step_ms']:.2f} ms ({w['step_cpu_ms']:.2f} CPU), "
            f"{w['resets']} resets of {w['reset_ms']:.0f} ms, {w['cpu_s']} CPU s"
        )
    lines.append(f"{'scenario':16s} {'steps':>6s} {'CPU ms/step':>12s} {'episodes':>9s}")
    lines += [
        f"{n:16s} {s['steps']:6d} {s['cpu_ms_per_step']:12.2f} {s['episodes']:9d}" for n, s in r["scenarios"].items()
    ]
    lines.append("share of the loop: " + ", ".join(f"{k} {v:.1%}" for k, v in r["split"].items()))
    return "\n".join(lines)
