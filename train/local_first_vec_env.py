"""A SubprocVecEnv whose first env steps in the training process itself (``wheelnav train``'s default).

SB3's :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` runs every env in a worker process; with
the recipe's 2 envs on this 2-core machine that is 3 processes: the main process (policy forward,
rollout buffer) and two workers that idle while it works. The main process's sends and waits beyond
the envs' steps were 15-34 % of the loop (``wheelnav bench train``, docs/experiments.md "PPO training
throughput (issue 31)"): a worker woken by the first action takes the main process's core before it
sends the second, and the workers wait for a core. :class:`LocalFirstVecEnv` keeps env 0 in this
process and the others in workers: the actions go to the workers first, then env 0 steps here while
they step, then their answers are read. Two processes for two envs.

The episodes are the same: each env is built by its own factory with its own seed, and env 0's step
follows the worker's protocol (``TimeLimit.truncated``, ``terminal_observation``, reset at the episode's
end) line for line; the seed-0 runs of 8192 and 32768 steps end on the same weights as with
SubprocVecEnv (tests/test_local_first_vec_env.py checks steps and weights).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env import SubprocVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv
from stable_baselines3.common.vec_env.patch_gym import _patch_env


class LocalPipe:
    """Stands for a worker's pipe end: ``send`` keeps the command, ``recv`` runs it on the env here and
    returns what SB3's worker (``subproc_vec_env._worker``) would have sent back; ``close``, which gets
    no answer, runs on ``send``."""

    def __init__(self, env_fn: Callable[[], gym.Env]):
        self.env = _patch_env(env_fn())
        self._command: tuple[str, Any] | None = None

    def send(self, command: tuple[str, Any]) -> None:
        self._command = command
        if command[0] == "close":  # SubprocVecEnv.close sends it and reads no answer
            self.recv()

    def recv(self) -> Any:
        if self._command is None:
            raise RuntimeError("LocalPipe.recv() without a command sent")
        (cmd, data), self._command = self._command, None
        env = self.env
        if cmd == "step":
            observation, reward, terminated, truncated, info = env.step(data)
            done = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            reset_info: dict = {}
            if done:
                info["terminal_observation"] = observation
                observation, reset_info = env.reset()
            return observation, reward, done, info, reset_info
        if cmd == "reset":
            seed, options = data
            return env.reset(seed=seed, **({"options": options} if options else {}))
        if cmd == "close":
            env.close()
            return None
        if cmd == "render":
            return env.render()
        if cmd == "get_spaces":
            return env.observation_space, env.action_space
        if cmd == "env_method":
            name, args, kwargs = data
            return env.get_wrapper_attr(name)(*args, **kwargs)
        if cmd == "get_attr":
            return env.get_wrapper_attr(data)
        if cmd == "has_attr":
            try:
                env.get_wrapper_attr(data)
            except AttributeError:
                return False
            return True
        if cmd == "set_attr":
            return env.set_wrapper_attr(*data)
        if cmd == "is_wrapped":
            return is_wrapped(env, data)
        raise NotImplementedError(f"LocalPipe: {cmd!r}")

    def close(self) -> None:
        """Nothing to close: the env closes on the ``close`` command."""


class LocalFirstVecEnv(SubprocVecEnv):
    """Env 0 in this process, envs 1.. in SubprocVecEnv workers (``start_method`` as SubprocVecEnv's)."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]], start_method: str | None = None):
        if len(env_fns) < 2:
            raise ValueError("LocalFirstVecEnv needs 2 envs or more (one env: DummyVecEnv)")
        local = LocalPipe(env_fns[0])
        try:
            super().__init__(env_fns[1:], start_method)
        except BaseException:
            local.env.close()
            raise
        self.remotes = (local, *self.remotes)
        VecEnv.__init__(self, len(env_fns), self.observation_space, self.action_space)

    def step_async(self, actions: np.ndarray) -> None:
        for remote, action in zip(self.remotes[1:], actions[1:], strict=True):
            remote.send(("step", action))
        self.remotes[0].send(("step", actions[0]))  # stepped by step_wait's first recv, while the workers step
        self.waiting = True
