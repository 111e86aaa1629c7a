"""``wheelnav bench shared``: SharedControl-v0 (the classical stack inside) against Sidewalk-v0, and
where each 10 Hz tick's time goes.

* ``shared_steps_per_s``: control steps per second of one ``SharedControlEnv`` (``--scenario``, its
  default user), driven by a constant action (``--action``, default α = 0.5, no residual), reset on
  episode end (reset time excluded); the best of ``--repeats``.
* ``sidewalk_steps_per_s``: the same for Sidewalk-v0 alone (no stack), driven by the joystick read from
  its observation (as ``wheelnav bench env``), in the same process and run.
* ``stack_median_us``: the median per tick of the classical stack's work (``ClassicalController.step``
  plus the shield's arbitration in ``SharedAutonomy.command``), µs; ``stack_mean_us`` its mean.
* ``stages_us``: µs per tick by stage, from a separate timed run of the same episodes. Each stage is a set
  of functions wrapped here, by this bench alone (``time.perf_counter_ns`` around each call; the product
  code has no timing in it), and the stages do not nest: ``physics`` (``step_control``: motor command
  held over the physics substeps), ``laser`` (``TiltedLaser.scan``: the rays and the noise),
  ``curb_detection`` (``Perception.update``: curb detection, the frontal drop, the curb tracker and the
  hazard memories' update), ``localisation`` (the localiser's predict, GPS update and
  estimate), ``navigator_planner`` (``Navigation.update``: the navigator, PlanAlgo's detour, the joystick
  events),
  ``hazard_memory`` (the remembered drops and obstacles as hazards, each tick), ``arbiter_guard``
  (:func:`classic.arbitration.arbiter.arbitrate`, the swept guard inside it: the controller's and the
  shield's calls), ``observation`` (the shared-control observation and Sidewalk-v0's own, which the
  shared env computes beneath it), ``user`` (the simulated user's stick); ``other``: the rest of the tick
  (the env's reward, falls and collision checks, info, the wrappers' bookkeeping). ``stages_cpu_us``: the
  same in this thread's CPU time (``time.thread_time_ns``): what each stage costs, whatever else runs on
  the cores (wall time also counts the waits for a core).
* ``shared_cpu_steps_per_s``, ``sidewalk_cpu_steps_per_s``: the same per second of this process's CPU
  time (``time.process_time``): less sensitive than wall time to other processes sharing the cores.
* ``timing_overhead_ratio``: steps per CPU-second untimed / timed (the wrappers' own cost; 1.0 = none).
* ``rss_mb``: resident memory of the process after the runs.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from collections import defaultdict

import numpy as np

from classic.errors import ConfigError
from train.benchmarks.env import _Clock, _policy, _rss_mb

_INHERITED = object()
"""Marks a timed method its class inherits (restored by deleting the wrapper)."""

STAGES = (
    "physics",
    "laser",
    "curb_detection",
    "localisation",
    "navigator_planner",
    "hazard_memory",
    "arbiter_guard",
    "observation",
    "user",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="city", help="scenario name or file (default city)")
    parser.add_argument("--steps", type=int, default=1500, help="control steps per measurement (default 1500)")
    parser.add_argument("--repeats", type=int, default=2, help="measurements of each throughput (best reported)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--action", default="0,0,0", metavar="A0,A1,A2", help="the constant SharedControl-v0 action (default 0,0,0)"
    )


def _parse_action(text: str) -> np.ndarray:
    try:
        a = np.array([float(x) for x in text.split(",")], np.float32)
    except ValueError:
        raise ConfigError(f"--action: three comma-separated numbers in [-1, 1], got {text!r}") from None
    if a.shape != (3,) or not np.all(np.abs(a) <= 1.0):
        raise ConfigError(f"--action: three comma-separated numbers in [-1, 1], got {text!r}")
    return a


def _stage_targets(env) -> dict[str, list[tuple[object, str]]]:
    """(owner, attribute) of the functions each stage times (module docstring); ``env`` a reset
    SharedControlEnv (its localiser's class is known only then)."""
    import classic.controller as controller
    import policies.contract as contract
    import wheelenv.env as sidewalk
    from classic.navigation.stage import Navigation
    from classic.perception.stage import Perception
    from policies.contract import ObservationBuilder
    from wheelenv.sensors.laser import TiltedLaser

    loc = type(env.core.ctl.localization.localizer)
    return {
        "physics": [(sidewalk, "step_control")],
        "laser": [(TiltedLaser, "scan")],
        "curb_detection": [(Perception, "update")],
        "localisation": [(loc, "predict"), (loc, "update_gps"), (loc, "estimate")],
        "navigator_planner": [(Navigation, "update")],
        "hazard_memory": [(Perception, "drop_hazards"), (Perception, "obstacle_hazards")],
        "arbiter_guard": [(controller, "arbitrate"), (contract, "arbitrate")],
        "observation": [(ObservationBuilder, "build"), (type(env.base.observer), "observe")],
        "user": [(type(env.base.user), "act")],
    }


@contextlib.contextmanager
def _timed(targets: dict[str, list[tuple[object, str]]], totals: dict[str, int], cpu_totals: dict[str, int]):
    """Wrap each target so its calls add their wall ns to ``totals[stage]`` and their CPU ns (this
    thread's, ``time.thread_time_ns``) to ``cpu_totals[stage]``; nested calls of timed functions (a stage
    inside another) count once, in the outer one. Restores the originals on exit."""
    depth = [0]
    saved = []

    def wrap(stage: str, fn):
        def timed(*args, **kwargs):
            if depth[0]:
                return fn(*args, **kwargs)
            depth[0] += 1
            c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
            try:
                return fn(*args, **kwargs)
            finally:
                totals[stage] += time.perf_counter_ns() - t0
                cpu_totals[stage] += time.thread_time_ns() - c0
                depth[0] -= 1

        return timed

    try:
        for stage, pairs in targets.items():
            for owner, name in pairs:
                saved.append((owner, name, vars(owner).get(name, _INHERITED)))
                setattr(owner, name, wrap(stage, getattr(owner, name)))
        yield
    finally:
        for owner, name, original in reversed(saved):
            if original is _INHERITED:
                delattr(owner, name)
            else:
                setattr(owner, name, original)


def _shared_run(env, action: np.ndarray, steps: int, seed: int, stack_us: list | None = None) -> tuple[float, float]:
    """(steps/s, steps per CPU-second) of ``steps`` SharedControl-v0 steps with ``action`` (resets
    excluded). With ``stack_us``,
    the µs of each tick's classical stack (controller step plus the shield) appended to it."""
    core = env.core
    clock = _Clock()
    env.reset(seed=seed)
    restore = None
    if stack_us is not None:
        step, command = core.ctl.step, core.command
        acc = [0]

        def timed_step(frame):
            t0 = time.perf_counter_ns()
            out = step(frame)
            acc[0] += time.perf_counter_ns() - t0
            return out

        def timed_command(a):
            t0 = time.perf_counter_ns()
            out = command(a)
            stack_us.append((acc[0] + time.perf_counter_ns() - t0) / 1e3)
            acc[0] = 0
            return out

        core.ctl.step, core.command = timed_step, timed_command
        restore = (step, command)
    clock.start()
    for _ in range(steps):
        _obs, _r, term, trunc, _info = env.step(action)
        if term or trunc:
            clock.stop()
            env.reset()
            clock.start()
    clock.stop()
    if restore is not None:
        del core.ctl.step, core.command
    return steps / clock.wall_s, steps / clock.cpu_s


def _sidewalk_run(env, steps: int, seed: int) -> tuple[float, float]:
    act = _policy(env)
    clock = _Clock()
    obs, _ = env.reset(seed=seed)
    clock.start()
    for _ in range(steps):
        obs, _r, term, trunc, _info = env.step(act(obs))
        if term or trunc:
            clock.stop()
            obs, _ = env.reset()
            clock.start()
    clock.stop()
    return steps / clock.wall_s, steps / clock.cpu_s


def measure(args: argparse.Namespace) -> dict:
    from wheelenv.env import SidewalkEnv
    from wheelenv.shared_control import SharedControlEnv

    if args.steps < 10 or args.repeats < 1:
        raise ConfigError("--steps must be >= 10 and --repeats >= 1")
    action = _parse_action(args.action)
    shared = SharedControlEnv(args.scenario)
    sidewalk = SidewalkEnv(args.scenario)
    try:
        shared_rates, sidewalk_rates, stack_us = [], [], []
        for _ in range(args.repeats):
            shared_rates.append(_shared_run(shared, action, args.steps, args.seed))
            sidewalk_rates.append(_sidewalk_run(sidewalk, args.steps, args.seed))
        _shared_run(shared, action, args.steps, args.seed, stack_us)
        totals: dict[str, int] = defaultdict(int)
        cpu_totals: dict[str, int] = defaultdict(int)
        shared.reset(seed=args.seed)
        with _timed(_stage_targets(shared), totals, cpu_totals):
            timed_rate, timed_cpu_rate = _shared_run(shared, action, args.steps, args.seed)
    finally:
        shared.close()
        sidewalk.close()
    stages = {s: round(totals[s] / args.steps / 1e3, 1) for s in STAGES}
    stages["other"] = round(1e6 / timed_rate - sum(stages.values()), 1)
    cpu_stages = {s: round(cpu_totals[s] / args.steps / 1e3, 1) for s in STAGES}
    cpu_stages["other"] = round(1e6 / timed_cpu_rate - sum(cpu_stages.values()), 1)
    best = max(r for r, _ in shared_rates)
    best_cpu = max(c for _, c in shared_rates)
    return {
        "scenario": args.scenario,
        "steps": args.steps,
        "action": action.tolist(),
        "shared_steps_per_s": round(best, 1),
        "shared_steps_per_s_median": round(statistics.median(r for r, _ in shared_rates), 1),
        "shared_cpu_steps_per_s": round(best_cpu, 1),
        "sidewalk_steps_per_s": round(max(r for r, _ in sidewalk_rates), 1),
        "sidewalk_steps_per_s_median": round(statistics.median(r for r, _ in sidewalk_rates), 1),
        "sidewalk_cpu_steps_per_s": round(max(c for _, c in sidewalk_rates), 1),
        "stack_median_us": round(statistics.median(stack_us), 1),
        "stack_mean_us": round(statistics.fmean(stack_us), 1),
        "tick_us": round(1e6 / best, 1),
        "stages_us": stages,
        "stages_cpu_us": cpu_stages,
        "timing_overhead_ratio": round(best_cpu / timed_cpu_rate, 3),
        "rss_mb": round(_rss_mb(), 1),
    }


def format_table(r: dict) -> str:
    lines = [
        f"SharedControl-v0 ({r['scenario']}, action {r['action']}): {r['shared_steps_per_s']:.0f} steps/s "
        f"(median {r['shared_steps_per_s_median']:.0f}), {r['tick_us']:.0f} µs per tick",
        f"  per CPU-second: {r['shared_cpu_steps_per_s']:.0f} steps",
        f"Sidewalk-v0 alone: {r['sidewalk_steps_per_s']:.0f} steps/s (median {r['sidewalk_steps_per_s_median']:.0f}), "
        f"{r['sidewalk_cpu_steps_per_s']:.0f} per CPU-second",
        f"classical stack per tick: median {r['stack_median_us']:.0f} µs, mean {r['stack_mean_us']:.0f} µs",
        "",
        f"{'stage':20s} {'µs/tick':>9s} {'CPU µs':>9s}",
    ]
    lines += [f"{name:20s} {us:9.1f} {r['stages_cpu_us'][name]:9.1f}" for name, us in r["stages_us"].items()]
    lines += ["", f"timing overhead x{r['timing_overhead_ratio']:.3f}, RSS {r['rss_mb']:.0f} MB"]
    return "\n".join(lines)
