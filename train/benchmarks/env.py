"""``wheelnav bench env``: SidewalkEnv throughput against its bare physics, memory, 2-process scaling.

* ``steps_per_s``: control steps per second of one ``SidewalkEnv`` on a training scenario (``city``,
  laser on, ``train`` users), driven by the joystick read from the observation (the manual
  controller's mapping), reset on episode end (reset time excluded here, reported as ``reset_ms``).
* ``physics_only_steps_per_s``: the same episodes replayed bare (same commands, same resets, so the
  same trajectories and contacts): per control step one motor command, ``substeps`` stepSimulation
  calls and the laser's one 181-ray ``rayTestBatch`` from its mount, nothing else.
* ``overhead_ratio`` = physics_only / env: what our Python around the physics costs (1.0 = nothing).
* ``cpu_steps_per_s``, ``physics_only_cpu_steps_per_s``, ``overhead_ratio_cpu``: the same per second
  of the measuring process's CPU time (``time.process_time``): steps per core-second, less sensitive
  than wall time to other processes sharing the cores.
* ``gps_us_per_fix``, ``odometry_us_per_sample``: the two simulated sensors alone, in the measuring
  process: a fresh ``GpsSimulator`` with the env's preset and frame sampled at the 10 Hz control rate
  along a 0.8 m/s line (µs per 5 Hz fix returned), and ``WheelEncoders.from_wheel_angles`` at 10 Hz
  (µs per sample); the best of ``--repeats``.
* ``rss_mb``: resident memory of the measuring process after the run (one env); ``vec_worker_rss_mb``:
  the largest of the two worker processes.
* ``vec2_steps_per_s``: total steps/s of 2 envs stepping at once in 2 processes (multiprocessing, no
  SB3 in the workers, so their RSS is the env's: an SB3 SubprocVecEnv worker also imports torch,
  ~+180 MB); ``scaling_2proc`` = vec2 / single; ``scaling_2proc_cpu`` = the two workers' summed steps
  per CPU-second / the single env's: the scaling with two free cores (1.0 each: no contention
  between the processes themselves), which the wall-clock figure shows only on an idle machine.

Every measurement runs in a spawned process with one BLAS/OpenMP thread (:func:`train.threads.one_thread_children`), the
single env as each of the two vec workers, so the scaling figure compares like with like.
Each figure is measured ``--repeats`` times; the best is reported (the median under ``*_median``),
since other processes share the cores.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import queue
import statistics
import time

import numpy as np

from classic.errors import ConfigError
from train.threads import one_thread_children


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="city", help="scenario name or file (default city)")
    parser.add_argument("--user", default="train", help="user preset or pool (default train)")
    parser.add_argument("--steps", type=int, default=2000, help="control steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="measurements of each figure (best reported)")
    parser.add_argument("--no-vec", action="store_true", help="skip the 2-process measurement")
    parser.add_argument("--seed", type=int, default=0)


def _policy(env):
    """Action from the observation's joystick, as the manual controller would drive (obs -> action)."""
    c = env.conf
    kv = c.stick_v_full_m_s / c.chair.max_speed_m_s
    kr = c.stick_v_full_m_s / c.chair.max_reverse_m_s if c.chair.max_reverse_m_s > 0 else 0.0
    kw = c.stick_omega_full_rad_s / c.chair.max_omega_rad_s

    def act(obs) -> np.ndarray:
        f, t = obs["joystick"].tolist()
        return np.array([f * (kv if f >= 0 else kr), t * kw], np.float32)

    return act


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


class _Clock:
    """Wall (perf_counter) and this process's CPU time (process_time), summed over start/stop spans."""

    def __init__(self):
        self.wall_s = self.cpu_s = 0.0

    def start(self) -> None:
        self._w, self._c = time.perf_counter(), time.process_time()

    def stop(self) -> None:
        self.wall_s += time.perf_counter() - self._w
        self.cpu_s += time.process_time() - self._c


def _env_run(env, steps: int, seed: int) -> tuple[float, float, float, list, set]:
    """(steps/s and steps per CPU-second without resets, mean reset ms, the commands sent, the step
    indices that reset)."""
    act = _policy(env)
    commands, resets, reset_s = [], set(), []
    clock = _Clock()

    def reset(**kw):
        t1 = time.perf_counter()
        out = env.reset(**kw)
        reset_s.append(time.perf_counter() - t1)
        return out

    obs, _ = reset(seed=seed)
    clock.start()
    for k in range(steps):
        cmd = env.action_to_command(act(obs))
        commands.append((cmd.v_m_s, cmd.omega_rad_s))
        obs, _r, term, trunc, _info = env.step_command(cmd)
        if term or trunc:
            clock.stop()
            obs, _ = reset()
            resets.add(k)
            clock.start()
    clock.stop()
    return steps / clock.wall_s, steps / clock.cpu_s, 1e3 * statistics.fmean(reset_s), commands, resets


def _physics_run(env, seed: int, commands: list, resets: set) -> tuple[float, float]:
    """The same episodes' bare physics: replay the commands (same resets), with per control step one
    motor command, ``substeps`` stepSimulation calls and the laser's one rayTestBatch from its mount.
    Returns (steps/s, steps per CPU-second)."""
    import pybullet as p

    from wheelenv.world.physics import step_control

    conf = env.conf
    lc = conf.laser
    env.reset(seed=seed)
    body = env.laser._dirs_body
    clock = _Clock()
    clock.start()
    for k, (v, w) in enumerate(commands):
        chair, cid = env.chair, env.client_id
        chair.command(v, w)
        step_control(cid, conf.physics)
        pos, rot = chair.pose3d()
        mount = pos + rot[:, 0] * lc.forward_m + rot[:, 2] * (lc.height_m - chair.wheel_radius_m)
        c, s = rot[0, 0], rot[1, 0]
        n = float(np.hypot(c, s))
        dirs = body @ np.array([[c / n, s / n, 0.0], [-s / n, c / n, 0.0], [0.0, 0.0, 1.0]])
        p.rayTestBatch(mount + dirs * lc.ray_start_m, mount + dirs * lc.max_range_m, numThreads=1, physicsClientId=cid)
        if k in resets:
            clock.stop()
            env.reset()
            clock.start()
    clock.stop()
    return len(commands) / clock.wall_s, len(commands) / clock.cpu_s


def _worker(scenario: str, user: str, steps: int, seed: int, barrier, results) -> None:
    """One process: build the env, wait for the other, run ``steps``; report (seconds, RSS MB, CPU s)."""
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv(scenario, user)
    act = _policy(env)
    obs, _ = env.reset(seed=seed)
    barrier.wait()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        obs, _r, term, trunc, _info = env.step(act(obs))
        if term or trunc:
            obs, _ = env.reset()
    results.put((time.perf_counter() - t0, _rss_mb(), time.process_time() - c0))
    env.close()


def _collect(procs, results) -> list:
    """One result per process; a child that died without one is an error, not a hang."""
    out = []
    while len(out) < len(procs):
        try:
            out.append(results.get(timeout=1.0))
        except queue.Empty:
            if not any(proc.is_alive() for proc in procs) and results.empty():
                raise ConfigError("a benchmark process exited without a result") from None
    for proc in procs:
        proc.join()
    return out


def _vec_run(scenario: str, user: str, steps: int, seed: int) -> tuple[float, float, float]:
    """(total steps/s of 2 envs in 2 processes running at once, largest worker RSS MB, summed steps per
    CPU-second of the two)."""
    ctx = mp.get_context("spawn")
    barrier, results = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(scenario, user, steps, seed + i, barrier, results)) for i in range(2)]
    with one_thread_children():
        for proc in procs:
            proc.start()
    out = _collect(procs, results)
    return 2 * steps / max(o[0] for o in out), max(o[1] for o in out), sum(steps / o[2] for o in out)


def _sensor_costs(env, steps: int, seed: int) -> tuple[float, float]:
    """(µs per GPS fix, µs per odometry sample) of fresh sensors like the env's, at the 10 Hz control rate."""
    from wheelenv.observation import AnchoredFrame
    from wheelenv.sensors.gps import GpsSimulator
    from wheelenv.sensors.odometry import WheelEncoders

    dt = env.conf.physics.control_dt_s
    rng_gps, rng_odo = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    gps = GpsSimulator(env.gps.conf, AnchoredFrame(env.scenario.route.frame), rng_gps)
    x0, y0 = env.start_pose.x_m, env.start_pose.y_m
    fixes = 0
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * dt
        fixes += gps.sample(t, x0 + 0.8 * t, y0, 0.1) is not None
    gps_us = 1e6 * (time.perf_counter() - t0) / max(fixes, 1)
    enc = WheelEncoders(env.encoders.conf, rng_odo)
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        enc.from_wheel_angles(k * dt, 0.47 * k * dt, 0.5 * k * dt, dt)
    return gps_us, 1e6 * (time.perf_counter() - t0) / steps


def _single(scenario: str, user: str, steps: int, repeats: int, seed: int, results) -> None:
    """One process, one env: ``repeats`` x (env run, physics-only replay); reports the rates and RSS."""
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv(scenario, user)
    runs = []
    try:
        for k in range(repeats):
            rate, cpu_rate, rms, commands, resets = _env_run(env, steps, seed + k)
            runs.append((rate, cpu_rate, rms, *_physics_run(env, seed + k, commands, resets)))
        sensors = [_sensor_costs(env, steps, seed + k) for k in range(repeats)]
        rss = _rss_mb()
    finally:
        env.close()
    results.put((runs, rss, [min(col) for col in zip(*sensors, strict=True)]))


def measure(args: argparse.Namespace) -> dict:
    from wheelenv.env import SidewalkEnv

    if args.steps < 10 or args.repeats < 1:
        raise ConfigError("--steps must be >= 10 and --repeats >= 1")
    SidewalkEnv(args.scenario, args.user).close()  # bad names fail here, with their own message
    # the single-env figures come from a spawned process too: the same conditions as each vec worker
    ctx = mp.get_context("spawn")
    results = ctx.Queue()
    proc = ctx.Process(target=_single, args=(args.scenario, args.user, args.steps, args.repeats, args.seed, results))
    with one_thread_children():
        proc.start()
    [(runs, rss, (gps_us, odo_us))] = _collect([proc], results)
    env_rates, env_cpu, reset_ms, phys_rates, phys_cpu = (list(col) for col in zip(*runs, strict=True))
    out = {
        "scenario": args.scenario,
        "user": args.user,
        "steps": args.steps,
        "repeats": args.repeats,
        "steps_per_s": max(env_rates),
        "steps_per_s_median": statistics.median(env_rates),
        "physics_only_steps_per_s": max(phys_rates),
        "physics_only_steps_per_s_median": statistics.median(phys_rates),
        "overhead_ratio": max(phys_rates) / max(env_rates),
        "overhead_ratio_median": statistics.median(p / e for p, e in zip(phys_rates, env_rates, strict=True)),
        "cpu_steps_per_s": max(env_cpu),
        "cpu_steps_per_s_median": statistics.median(env_cpu),
        "physics_only_cpu_steps_per_s": max(phys_cpu),
        "physics_only_cpu_steps_per_s_median": statistics.median(phys_cpu),
        "overhead_ratio_cpu": max(phys_cpu) / max(env_cpu),
        "overhead_ratio_cpu_median": statistics.median(p / e for p, e in zip(phys_cpu, env_cpu, strict=True)),
        "reset_ms": statistics.median(reset_ms),
        "gps_us_per_fix": gps_us,
        "odometry_us_per_sample": odo_us,
        "rss_mb": rss,
    }
    if not args.no_vec:
        vec_rates, worker_rss, vec_cpu = [], [], []
        for k in range(args.repeats):
            rate, wrss, cpu_rate = _vec_run(args.scenario, args.user, args.steps, args.seed + k)
            vec_rates.append(rate)
            worker_rss.append(wrss)
            vec_cpu.append(cpu_rate)
        out.update(
            {
                "vec2_steps_per_s": max(vec_rates),
                "vec2_steps_per_s_median": statistics.median(vec_rates),
                "scaling_2proc": max(vec_rates) / max(env_rates),
                "scaling_2proc_cpu": max(vec_cpu) / max(env_cpu),
                "vec_worker_rss_mb": max(worker_rss),
            }
        )
    return out


def format_table(result: dict) -> str:
    lines = [
        f"SidewalkEnv on {result['scenario']} ({result['user']} users), {result['steps']} steps x "
        f"{result['repeats']} (best / median)"
    ]
    rows = [
        ("env steps/s", "steps_per_s", "{:.0f}"),
        ("physics-only steps/s", "physics_only_steps_per_s", "{:.0f}"),
        ("overhead ratio", "overhead_ratio", "{:.3f}"),
        ("env steps per CPU-s", "cpu_steps_per_s", "{:.0f}"),
        ("physics-only per CPU-s", "physics_only_cpu_steps_per_s", "{:.0f}"),
        ("overhead ratio (CPU time)", "overhead_ratio_cpu", "{:.3f}"),
        ("vec2 steps/s (2 procs)", "vec2_steps_per_s", "{:.0f}"),
    ]
    for label, key, fmt in rows:
        if key in result:
            lines.append(f"{label:28s} {fmt.format(result[key])} / {fmt.format(result[key + '_median'])}")
    lines.append(f"{'reset (median)':28s} {result['reset_ms']:.1f} ms")
    if "gps_us_per_fix" in result:
        lines.append(f"{'GPS sample per fix (best)':28s} {result['gps_us_per_fix']:.1f} us")
        lines.append(f"{'odometry per sample (best)':28s} {result['odometry_us_per_sample']:.1f} us")
    lines.append(f"{'RSS (1 env process)':28s} {result['rss_mb']:.0f} MB")
    if "vec2_steps_per_s" in result:
        lines.append(
            f"{'scaling to 2 processes':28s} {result['scaling_2proc']:.2f}x "
            f"(per CPU-second: {result['scaling_2proc_cpu']:.2f}x)"
        )
        lines.append(f"{'RSS per vec worker (max)':28s} {result['vec_worker_rss_mb']:.0f} MB")
    return "\n".join(lines)
