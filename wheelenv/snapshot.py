"""A whole episode's state at one tick, to come back to it without re-simulating the ticks before.

:func:`take` saves an environment mid-episode (a :class:`wheelenv.env.SidewalkEnv`, or a
:class:`wheelenv.shared_control.SharedControlEnv` with the classical stack inside, and any wrappers
around either); :meth:`EnvSnapshot.restore` puts it back. The state of an episode is far more than the
physics: the simulated user's goal, lag and impairment state, the localiser's filter, the navigator's
plan, the hazard memories, the GPS error process and every random Generator. So a snapshot is two
parts:

* the physics: pybullet's ``saveBullet`` (bodies' poses and velocities, joint states and the contact
  cache), kept as bytes; pybullet's in-memory ``saveState`` does not survive the ``resetSimulation``
  every episode starts with (:meth:`wheelenv.env.SidewalkEnv._build_world`);
* everything else: a deep copy of each wrapper's and environment's attributes (``__dict__``), with the
  environment objects themselves shared, not copied, so references between them stay references.

Restoring needs the snapshot's world in pybullet: reset the same environment with the same seed and
options first (the world is built from the seed, bit for bit), then :meth:`EnvSnapshot.restore`. It
checks that the episode and the body count are the snapshot's and raises :class:`SnapshotError`
otherwise. The episode then goes on exactly as the uninterrupted one would have
(``tests/test_snapshot.py``: observations, rewards and infos equal, step for step).
"""

from __future__ import annotations

import copy
import os
import tempfile
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import pybullet as p


class SnapshotError(RuntimeError):
    """A snapshot restored into an environment that is not at the start of the snapshot's episode."""


def _objects(env: gym.Env) -> list[Any]:
    """The objects holding an episode's state: each wrapper down to the environment, and the
    SidewalkEnv inside a SharedControlEnv."""
    out, e = [], env
    while True:
        out.append(e)
        if not isinstance(e, gym.Wrapper):
            break
        e = e.env
    base = getattr(e, "base", None)
    if base is not None:
        out.append(base)
    return out


def _sidewalk(env: gym.Env):
    u = env.unwrapped
    return getattr(u, "base", u)


@dataclass(frozen=True)
class EnvSnapshot:
    """One episode's state at one tick (module docstring); restore with :meth:`restore`."""

    episode_seed: int
    """The SidewalkEnv's episode seed: the world the snapshot belongs to."""
    num_bodies: int
    object_ids: tuple[int, ...]
    """``id()`` of the environment objects saved, in :func:`_objects` order: restored into those only."""
    bullet: bytes
    """pybullet's ``saveBullet`` file."""
    state: tuple[dict, ...]
    """Deep copies of the objects' ``__dict__``."""

    def restore(self, env: gym.Env) -> None:
        """Put this state back into ``env``, just reset with the snapshot episode's seed and options."""
        objs = _objects(env)
        base = _sidewalk(env)
        cid = base.client_id
        if tuple(id(o) for o in objs) != self.object_ids:
            raise SnapshotError("snapshot restored into another environment than the one it was taken from")
        if base.episode_seed != self.episode_seed or p.getNumBodies(physicsClientId=cid) != self.num_bodies:
            raise SnapshotError(
                f"snapshot of episode {self.episode_seed} restored into episode {base.episode_seed}: "
                "reset the environment with the snapshot episode's seed and options first"
            )
        fd, path = tempfile.mkstemp(suffix=".bullet")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(self.bullet)
            p.restoreState(fileName=path, physicsClientId=cid)
        finally:
            os.unlink(path)
        fresh = copy.deepcopy(self.state, {id(o): o for o in objs})
        for obj, attrs in zip(objs, fresh, strict=True):
            obj.__dict__.clear()
            obj.__dict__.update(attrs)


def take(env: gym.Env) -> EnvSnapshot:
    """The state of ``env`` now, mid-episode (module docstring)."""
    objs = _objects(env)
    base = _sidewalk(env)
    cid = base.client_id
    fd, path = tempfile.mkstemp(suffix=".bullet")
    os.close(fd)
    try:
        p.saveBullet(path, physicsClientId=cid)
        with open(path, "rb") as f:
            bullet = f.read()
    finally:
        os.unlink(path)
    state = copy.deepcopy(tuple(o.__dict__ for o in objs), {id(o): o for o in objs})
    return EnvSnapshot(
        int(base.episode_seed), p.getNumBodies(physicsClientId=cid), tuple(id(o) for o in objs), bullet, state
    )


__all__ = ["EnvSnapshot", "SnapshotError", "take"]
