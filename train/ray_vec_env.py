"""SB3's ``VecEnv`` whose environments live in Ray actors (one env, one CPU per actor), after
DLR-RM/stable-baselines3 issue #1345: the step protocol of SB3's ``SubprocVecEnv`` (auto-reset on episode
end, ``terminal_observation`` and ``TimeLimit.truncated`` in the info), so PPO trains the same on a
laptop's cores or a cluster's (``wheelnav train --backend ray``; docs/distributed.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs

from train.ray_backend import import_ray


class _EnvActor:
    """One environment in a Ray actor: SB3's SubprocVecEnv worker protocol."""

    def __init__(self, env_fn):
        from stable_baselines3.common.vec_env.patch_gym import _patch_env

        self.env = _patch_env(env_fn())

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info = {}
        if done:
            info["terminal_observation"] = obs
            obs, reset_info = self.env.reset()
        return obs, reward, done, info, reset_info

    def reset(self, seed, options):
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def get_attr(self, name):
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name):
        try:
            self.env.get_wrapper_attr(name)
        except AttributeError:
            return False
        return True

    def set_attr(self, name, value):
        setattr(self.env, name, value)

    def env_method(self, name, args, kwargs):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class):
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


class RayVecEnv(VecEnv):
    """SB3 ``VecEnv`` over Ray actors: ``env_fns[i]()`` builds env i inside its actor (one CPU each).
    With ``local_first`` (the default) env 0 steps in this process instead, while the actors step theirs,
    as :class:`train.local_first_vec_env.LocalFirstVecEnv` does locally: one process and one round trip
    fewer per step (the driver idles through the actors' steps otherwise). Ray must be initialised
    (:func:`init_ray`)."""

    def __init__(self, env_fns: list[Callable[[], Any]], local_first: bool = True):
        ray = import_ray()
        self._ray = ray
        actor = ray.remote(num_cpus=1)(_EnvActor)
        self._n_local = 1 if local_first and env_fns else 0
        self.local = _EnvActor(env_fns[0]) if self._n_local else None
        self.actors = [actor.remote(fn) for fn in env_fns[self._n_local :]]
        self.waiting = False
        self.closed = False
        obs_space, act_space = self.local.spaces() if self.local else ray.get(self.actors[0].spaces.remote())
        super().__init__(len(env_fns), obs_space, act_space)

    def _gather(self, indices, method: str, args: Callable[[int], tuple] = lambda i: ()) -> list:
        """``method(*args(i))`` on each env i of ``indices``: sent to the actors first, then run on env 0
        here, then the actors' results read; in index order."""
        idx, n = list(self._get_indices(indices)), self._n_local
        refs = [getattr(self.actors[i - n], method).remote(*args(i)) for i in idx if i >= n]
        here = {i: getattr(self.local, method)(*args(i)) for i in idx if i < n}
        there = iter(self._ray.get(refs))
        return [here[i] if i < n else next(there) for i in idx]

    def _call(self, method: str, *args, indices=None) -> list:
        return self._gather(indices, method, lambda i: args)

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [a.step.remote(act) for a, act in zip(self.actors, actions[self._n_local :], strict=True)]
        self._local_action = actions[0] if self._n_local else None
        self.waiting = True

    def step_wait(self):
        here = [self.local.step(self._local_action)] if self._n_local else []
        results = here + self._ray.get(self._pending)
        self.waiting = False
        obs, rews, dones, infos, self.reset_infos = zip(*results, strict=True)
        return _stack_obs(obs, self.observation_space), np.stack(rews), np.stack(dones), infos

    def reset(self):
        results = self._gather(None, "reset", lambda i: (self._seeds[i], self._options[i]))
        obs, self.reset_infos = zip(*results, strict=True)
        self._reset_seeds()
        self._reset_options()
        return _stack_obs(obs, self.observation_space)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            self._ray.get(self._pending)
        self._ray.get([a.close.remote() for a in self.actors])
        for a in self.actors:
            self._ray.kill(a)
        if self.local is not None:
            self.local.close()
        self.closed = True

    def get_images(self):
        return self._call("render")

    def has_attr(self, attr_name: str) -> bool:
        return all(self._call("has_attr", attr_name))

    def get_attr(self, attr_name: str, indices=None) -> list:
        return self._call("get_attr", attr_name, indices=indices)

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        self._call("set_attr", attr_name, value, indices=indices)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return self._call("env_method", method_name, method_args, method_kwargs, indices=indices)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return self._call("is_wrapped", wrapper_class, indices=indices)
