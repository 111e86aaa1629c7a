"""``wheelnav sim``: run one episode of the sidewalk simulator, show or record it, print a summary.

Controllers are a small registry (:data:`CONTROLLERS`, name -> "module:factory", imported lazily): a
factory takes the env and returns an object with ``command(frame) -> Command``. ``manual`` passes the
simulated user's stick through (full stick = the users module's ``v_full_m_s``/``omega_full_rad_s``);
``user-intent`` drives the user's unimpaired intent (an upper baseline). Later issues add theirs.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
from pathlib import Path

from classic.errors import ConfigError
from classic.types import Command, Frame

log = logging.getLogger(__name__)

CONTROLLERS: dict[str, tuple[str, str]] = {
    "manual": ("wheelnav.commands.sim:ManualController", "the user's stick passes through (scaled)"),
    "user-intent": ("wheelnav.commands.sim:IntentController", "the user's unimpaired intent"),
    "classical": ("wheelenv.shared_control:sim_classical", "ClassicalController, semi-autonomous"),
    "autonomous": ("wheelenv.shared_control:sim_autonomous", "ClassicalController, autonomous (test 3)"),
    "blend": ("wheelenv.shared_control:sim_blend", "fixed blend α = 0.5 of stick and navigator, shield on"),
    "learned": ("train.evaluation.evaluate:sim_learned", "learned residual on the classical stack, shield on"),
    "learned-noshield": ("train.evaluation.evaluate:sim_learned_noshield", "learned residual, shield off"),
}


class ManualController:
    """Joystick pass-through: v = forward x v_full, ω = turn x ω_full."""

    def __init__(self, env):
        self.v_full = env.conf.stick_v_full_m_s
        self.w_full = env.conf.stick_omega_full_rad_s

    def command(self, frame: Frame) -> Command:
        j = frame.joystick
        return Command(j.forward * self.v_full, j.turn * self.w_full, "joystick")


class IntentController(ManualController):
    """The simulated user's intent before impairments (privileged: reads the env's user)."""

    def __init__(self, env):
        super().__init__(env)
        self.env = env

    def command(self, frame: Frame) -> Command:
        j = self.env.intent
        return Command(j.forward * self.v_full, j.turn * self.w_full, "intent")


def make_controller(name: str, env):
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    module, _, attr = CONTROLLERS[name][0].partition(":")
    return getattr(importlib.import_module(module), attr)(env)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        default="thesis-square",
        metavar="NAME|FILE",
        help="a bundled scenario (thesis-square, thesis-line, thesis-corridor, thesis-wall, "
        "city), a FILE.gpx or a FILE.yaml (default thesis-square)",
    )
    parser.add_argument(
        "--user",
        default=None,
        metavar="PRESET|FILE",
        help="user preset (cooperative, tremor, laggy, low-vision, ...), train, heldout or a users YAML "
        "list (one entry drawn by the seed); default: the scenario's",
    )
    parser.add_argument(
        "--controller", default="manual", choices=sorted(CONTROLLERS), help="who drives (default manual)"
    )
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--video", metavar="OUT.mp4", help="record the episode as an MP4 (imageio-ffmpeg)")
    out.add_argument("--gif", metavar="OUT.gif", help="record the episode as an animated GIF")
    parser.add_argument("--show", action="store_true", help="show the episode in a window (needs a display)")
    parser.add_argument(
        "--camera",
        choices=("chase", "top", "map"),
        default="chase",
        help="for --video/--gif: pybullet's chase or top camera (320x240), or map: an 800x600 top-down view "
        "with the route, the laser's hits, the detected edges and which source drives (default chase)",
    )
    parser.add_argument(
        "--frame-every",
        type=int,
        default=2,
        metavar="N",
        help="record every N-th control step (default 2: 5 frames/s of sim time)",
    )
    parser.add_argument(
        "--start-from-gps",
        action="store_true",
        help="classical / autonomous: give the controller no start pose (§B.3 step 2); it waits at rest for "
        "a fix, places itself there headed along the route's nearest segment and starts from the nearest point "
        "ahead",
    )
    parser.add_argument("--max-steps", type=int, default=None, metavar="N", help="stop after N control steps")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--no-last-line",
        action="store_true",
        help="leave out the chair's safety supervisor and final limiter (wheelenv.last_line; on by default)",
    )


class _Recorder:
    """Streams frames into a GIF (pillow) or MP4 (ffmpeg) file."""

    def __init__(self, path: str, fps: float):
        import imageio.v2 as imageio

        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise ConfigError(f"cannot write {path}: no such directory {self.path.parent}")
        if self.path.suffix.lower() == ".gif":
            self._writer = imageio.get_writer(self.path, mode="I", duration=1000.0 / fps, loop=0)
        else:
            self._writer = imageio.get_writer(
                self.path, fps=fps, codec="libx264", macro_block_size=8, ffmpeg_log_level="error"
            )
        self.frames = 0

    def add(self, img) -> None:
        self._writer.append_data(img)
        self.frames += 1

    def close(self) -> None:
        self._writer.close()


def run_episode(args: argparse.Namespace) -> dict:
    """Run one episode as the arguments say; returns the summary dict."""
    from wheelenv.env import EnvConf, SidewalkEnv
    from wheelenv.last_line import LastLineConf, controller_estimate
    from wheelenv.render import RenderConf

    if args.frame_every < 1:
        raise ConfigError("--frame-every must be >= 1")
    record = args.video or args.gif
    for path, suffix in ((args.video, ".mp4"), (args.gif, ".gif")):
        if path and Path(path).suffix.lower() != suffix:
            raise ConfigError(f"{path}: expected a {suffix} file name")
    use_map = args.camera == "map"
    render_mode = "human" if args.show and not record else ("rgb_array" if record and not use_map else None)
    conf = EnvConf(
        render=RenderConf(camera="top" if use_map else args.camera),
        last_line=LastLineConf(enabled=not args.no_last_line),
    )
    user = args.user
    if user is not None and user.lower().endswith((".yaml", ".yml")):
        from wheelenv.users import users_from_file

        user = users_from_file(user)
    env = SidewalkEnv(args.scenario, user, render_mode=render_mode, conf=conf)
    recorder = view = None
    try:
        controller = make_controller(args.controller, env)
        if getattr(args, "start_from_gps", False):
            if not hasattr(getattr(controller, "policy", None), "ctl"):
                raise ConfigError(
                    f"--start-from-gps needs the classical or autonomous controller, not {args.controller}"
                )
            controller.start_known = False
        _obs, info = env.reset(seed=args.seed)
        start = (info["x_m"], info["y_m"])
        if record:
            recorder = _Recorder(record, env.metadata["render_fps"] / args.frame_every)
            if use_map:
                from wheelenv.topdown import MapView

                view = MapView(env)
            else:
                recorder.add(env.render())
        caption = f"{env.scenario.name} · {args.controller} · user {env.user_conf.name} · seed {args.seed}"
        distance, steps, ret, cost = 0.0, 0, 0.0, 0.0
        falls, collisions = 0, 0
        last = start
        trail = [start]
        terminated = truncated = False
        while not (terminated or truncated):
            frame = env.frame
            cmd = controller.command(frame)
            if view is not None and steps % args.frame_every == 0:
                recorder.add(view.frame(env.chair.pose(), frame, cmd, trail, caption))
            _obs, reward, terminated, truncated, info = env.step_command(cmd, controller_estimate(controller))
            steps += 1
            ret += reward
            cost += info["cost"]
            falls += int(info["fall"])
            collisions += int(info["collision"])
            distance += math.hypot(info["x_m"] - last[0], info["y_m"] - last[1])
            last = (info["x_m"], info["y_m"])
            trail.append(last)
            if view is None and recorder is not None and steps % args.frame_every == 0:
                recorder.add(env.render())
            if args.max_steps is not None and steps >= args.max_steps:
                break
        reason = (
            "goal"
            if info["reached_goal"]
            else "fall"
            if falls
            else "collision"
            if collisions
            else "time limit"
            if truncated
            else "max steps"
        )
        return {
            "scenario": env.scenario.name,
            "description": env.scenario.conf.description,
            "user": env.user_conf.name,
            "controller": args.controller,
            "seed": args.seed,
            "last_line": not args.no_last_line,
            "start_from_gps": bool(getattr(args, "start_from_gps", False)),
            "steps": steps,
            "time_s": round(env.t_s, 3),
            "distance_m": round(distance, 3),
            "path_length_m": round(env.scenario.length_m, 3),
            "goal_distance_m": round(info["goal_distance_m"], 3),
            "falls": falls,
            "collisions": collisions,
            "events": list(info["events"]),
            "reached_goal": bool(info["reached_goal"]),
            "end": reason,
            "return": round(ret, 4),
            "cost": round(cost, 4),
            "frames": recorder.frames if recorder else 0,
            "output": str(record) if record else None,
        }
    finally:
        if recorder is not None:
            recorder.close()
        env.close()


def run(args: argparse.Namespace) -> int:
    summary = run_episode(args)
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    print(f"scenario    {summary['scenario']}: {summary['description']}")
    print(f"user        {summary['user']}   controller {summary['controller']}   seed {summary['seed']}")
    print(f"time        {summary['time_s']:.1f} s ({summary['steps']} steps at 10 Hz)")
    print(
        f"distance    {summary['distance_m']:.2f} m driven (path {summary['path_length_m']:.2f} m, "
        f"{summary['goal_distance_m']:.2f} m left to the goal)"
    )
    print(
        f"falls       {summary['falls']}   collisions {summary['collisions']}   "
        f"events {', '.join(summary['events']) or 'none'}"
    )
    print(f"reached     {'yes' if summary['reached_goal'] else 'no'} (end: {summary['end']})")
    print(f"return      {summary['return']:.2f}   cost {summary['cost']:.2f}")
    if summary["output"]:
        print(f"recorded    {summary['frames']} frames to {summary['output']}")
    return 0
