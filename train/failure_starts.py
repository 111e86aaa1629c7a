"""Training episodes that start shortly before the stack's own falls and collisions (``failure_starts``).

Falls and collisions are rare (run 8's PPO met about 8 in 300 k steps), so a residual trained only
from the start of routes almost never sees the states it should learn to get out of. Reverse
curriculum (Florensa et al. 2017) and failure-seeking sampling (Uesato et al. 2019) start a share of
the episodes near failures instead. Here:

1. :func:`collect`: run the untrained residual (delta = 0: the base arbitration, which with the
   ``classical`` or ``imitate`` base and the shield on *is* the classical stack) on ``episodes``
   training episodes from seed ``seed`` on, and keep each episode's first fall or collision: its
   :class:`FailureStart` (the episode's reset seed, the tick of the event, the tick ``lead_s`` before it).
2. :class:`FailureStartWrapper`: at a reset, with probability ``share``, reset to a drawn start's seed
   and re-simulate ``start_tick`` ticks with delta = 0, then hand the chair to the policy.

Re-simulation, then snapshots. The state of an episode is far more than the physics (the simulated
user's goal, lag and impairment state, the localiser's filter, the navigator's plan, the GPS error
process and every Generator), so the first time a worker draws a start it re-simulates: the same seed
with the same config replays the same ticks, and the start is exact. It then keeps a
:class:`wheelenv.snapshot.EnvSnapshot` of that state (pybullet's ``saveBullet`` and a deep copy of the
rest), and the next draws of that start reset to its seed and restore the snapshot instead of
replaying its ``start_tick`` ticks (about 2,500 on the 2026-12-25 set: the replays were ~45 % of a
training run's env steps). The restored episode is the replayed one, step for step
(``tests/test_failure_starts.py``). A set is stamped with a fingerprint of the config parts that
shape an episode, and a set collected under another is refused.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from classic.errors import ConfigError
from wheelenv import snapshot as env_snapshot

log = logging.getLogger(__name__)

ZERO_DELTA = np.zeros(3, np.float32)
"""The residual's no-correction: the base arbitration itself."""


@dataclass(frozen=True)
class FailureStartConf:
    """``share`` of the training episodes (0: none, the default) start ``lead_s`` seconds before one of the
    base's falls or collisions, found on ``episodes`` training episodes from reset seed ``seed`` on (a
    range disjoint from validation's 10 000 and evaluation's seeds). ``path``: the set's JSON file; None:
    ``<run dir>/failure_starts.json``, collected when absent."""

    share: float = 0.0
    lead_s: float = 3.0
    episodes: int = 200
    seed: int = 20_000
    path: str | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.share <= 1.0:
            raise ConfigError(f"FailureStartConf.share must lie in [0, 1], got {self.share}")
        if not self.lead_s >= 0.0:
            raise ConfigError(f"FailureStartConf.lead_s must be >= 0 s, got {self.lead_s}")
        if self.episodes < 1:
            raise ConfigError(f"FailureStartConf.episodes must be >= 1, got {self.episodes}")


@dataclass(frozen=True)
class FailureStart:
    """Reset seed of the episode (:meth:`train.train.RandomisedEnv.reset`), its scenario, the tick (10 Hz
    steps after the reset) of its first fall or collision, the kind (``fall`` / ``collision``) and the
    tick the policy takes over (``event_tick`` - lead, at least 0)."""

    seed: int
    scenario: str
    event_tick: int
    event: str
    start_tick: int


def fingerprint(conf) -> str:
    """A hash of what shapes a training episode under the zero residual: the env and reward mapping, the
    randomisation, the shield, the base and its caps. A start set is valid only under the same."""
    from classic.config import to_mapping

    parts = {
        "env": conf.env,
        "randomisation": to_mapping(conf.randomisation),
        "shield": conf.shield,
        "residual_base": conf.residual_base,
        "cap_speed": conf.cap_speed,
        "cap_turn": conf.cap_turn,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _event(info: dict) -> str | None:
    return "fall" if info.get("fall") else "collision" if info.get("collision") else None


def collect(
    conf, fconf: FailureStartConf, workers: int = 1, progress: bool = False, partial: str | Path | None = None
) -> list[FailureStart]:
    """The base's first fall or collision on each of ``fconf.episodes`` training episodes (module docstring),
    in seed order. ``workers`` > 1 runs the episodes in that many spawned processes: an episode is a function
    of its reset seed alone, so the set is the same. ``progress``: a bar on stderr. ``partial``: a JSON-lines
    file each episode's outcome is appended to as it ends; a collection stopped and started again skips the
    episodes it holds (a file of another config or search is refused)."""
    seeds = range(fconf.seed, fconf.seed + fconf.episodes)
    known = _read_partial(Path(partial), conf, fconf) if partial is not None and Path(partial).is_file() else {}
    done = {seed: start for seed, start in known.items() if seed in seeds}
    if done:
        log.info("failure starts: %d of %d episodes already in %s", len(done), len(seeds), partial)
    todo = [s for s in seeds if s not in done]
    sink = _open_partial(Path(partial), conf, fconf, known) if partial is not None else None
    try:
        found = {**done, **_first_events(conf, fconf, todo, workers, progress, "failure starts", sink)}
    finally:
        if sink is not None:
            sink.close()
    return sorted((s for s in found.values() if s is not None), key=lambda s: s.seed)


def _partial_header(conf, fconf: FailureStartConf) -> dict:
    return {"fingerprint": fingerprint(conf), "lead_s": fconf.lead_s, "seed": fconf.seed}


def _read_partial(path: Path, conf, fconf: FailureStartConf) -> dict[int, FailureStart | None]:
    """The outcomes already collected into ``path`` (a torn last line, from a kill mid-write, is dropped)."""
    lines = path.read_text().splitlines()
    try:
        header = json.loads(lines[0]) if lines else None
    except ValueError:
        header = None
    if header != _partial_header(conf, fconf):
        raise ConfigError(f"failure starts: {path} was collected under another config or search; delete it")
    done: dict[int, FailureStart | None] = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            row = json.loads(line)
            done[int(row["seed"])] = None if row["start"] is None else FailureStart(**row["start"])
        except (ValueError, KeyError, TypeError) as exc:
            if number == len(lines):
                log.warning("failure starts: %s:%d is torn (%s); that episode runs again", path, number, exc)
                continue
            raise ConfigError(f"failure starts: {path}:{number}: not an episode outcome ({exc})") from exc
    return done


def _open_partial(path: Path, conf, fconf: FailureStartConf, done: dict[int, FailureStart | None]):
    """``path`` rewritten as its header and the ``done`` outcomes (a torn line gone, those of seeds outside
    this search kept), open for appending."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [_partial_header(conf, fconf)] + [_row(seed, start) for seed, start in sorted(done.items())]
    path.write_text("".join(json.dumps(row) + "\n" for row in rows))
    return path.open("a")


def _row(seed: int, start: FailureStart | None) -> dict:
    return {"seed": seed, "start": None if start is None else dataclasses.asdict(start)}


def _first_events(
    conf, fconf, seeds, workers: int, progress: bool, label: str, sink=None
) -> dict[int, FailureStart | None]:
    """Each reset seed's first fall or collision under the zero residual (None: the episode had none);
    each outcome also appended to ``sink`` (an open text file) as it comes."""
    from train.evaluation.parallel import imap_progress

    jobs = [(conf, fconf, seed) for seed in seeds]
    found: dict[int, FailureStart | None] = {}
    try:
        for seed, start in imap_progress(_seeded_first_event, jobs, workers, label, progress=progress):
            found[seed] = start
            if sink is not None:
                sink.write(json.dumps(_row(seed, start)) + "\n")
                sink.flush()
            if len(found) % 20 == 0:
                events = sum(s is not None for s in found.values())
                log.info("%s: %d / %d episodes, %d events", label, len(found), len(jobs), events)
    finally:
        _close_env()
    return found


_ENV: tuple[object, object] | None = None
"""This process's (conf, RandomisedEnv) of :func:`_first_event`, kept across its episodes."""


def _close_env() -> None:
    global _ENV
    if _ENV is not None:
        _ENV[1].close()
        _ENV = None


def _first_event(job) -> FailureStart | None:
    """The first fall or collision of the training episode of reset seed ``seed`` under the zero residual."""
    global _ENV
    conf, fconf, seed = job
    if _ENV is None or _ENV[0] != conf:
        from train.train import RandomisedEnv

        _close_env()
        _ENV = (conf, RandomisedEnv(conf, fconf.seed))
    env = _ENV[1]
    env.reset(seed=seed)
    base = env.current.unwrapped.base
    lead = round(fconf.lead_s / base.conf.physics.control_dt_s)
    tick = 0
    while True:
        _, _, terminated, truncated, info = env.step(ZERO_DELTA)
        tick += 1
        kind = _event(info)
        if kind is not None:
            return FailureStart(seed, base.scenario.name, tick, kind, max(tick - lead, 0))
        if terminated or truncated:
            return None


def stale_starts(conf, starts: list[FailureStart], workers: int = 1, progress: bool = False) -> list[FailureStart]:
    """The starts whose episode no longer ends as it was collected: replayed from its reset seed with the
    zero residual, its first fall or collision is not the recorded one (kind and tick). The config
    fingerprint cannot see a change to the simulator or the stack's code; this replay can. Each episode
    runs up to its event (about 10 s for 3,000 ticks), in ``workers`` processes."""
    found = _first_events(conf, conf.failure_starts, [s.seed for s in starts], workers, progress, "checking starts")
    return [s for s in starts if _outcome(found[s.seed]) != _outcome(s)]


def _outcome(start: FailureStart | None) -> tuple | None:
    """What a start's replay must reproduce (its start tick follows from the set's lead, not the episode)."""
    return None if start is None else (start.seed, start.scenario, start.event_tick, start.event)


def _seeded_first_event(job) -> tuple[int, FailureStart | None]:
    """(reset seed, :func:`_first_event`): the pool yields in the order episodes finish."""
    return job[2], _first_event(job)


def save(path: str | Path, starts: list[FailureStart], conf, fconf: FailureStartConf) -> None:
    payload = {
        "fingerprint": fingerprint(conf),
        "lead_s": fconf.lead_s,
        "episodes": fconf.episodes,
        "seed": fconf.seed,
        "starts": [dataclasses.asdict(s) for s in starts],
    }
    Path(path).write_text(json.dumps(payload, indent=1))


def load_starts(path: str | Path, conf) -> list[FailureStart]:
    """The starts of a set file; ConfigError when it is missing, malformed or collected under another config."""
    try:
        payload = json.loads(Path(path).read_text())
        starts = [FailureStart(**s) for s in payload["starts"]]
        stamp = payload["fingerprint"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"failure starts: cannot read {path}: {exc}") from exc
    if stamp != fingerprint(conf):
        raise ConfigError(f"failure starts: {path} was collected under another env / randomisation / base config")
    return starts


def prepare_starts(conf, out_dir: Path):
    """``conf`` with ``failure_starts.path`` resolved: the set collected into the run directory if the file
    is absent (in ``conf.n_envs`` processes, the training's own budget; logged with its count), checked
    against the config if present. Unchanged when share is 0."""
    fconf = conf.failure_starts
    if fconf.share <= 0.0:
        return conf
    path = Path(fconf.path) if fconf.path else Path(out_dir) / "failure_starts.json"
    if not path.is_file():
        log.info("failure starts: collecting from %d episodes of the base into %s", fconf.episodes, path)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(path.name + ".partial")
        found = collect(conf, fconf, workers=conf.n_envs, progress=conf.progress_bar, partial=partial)
        save(path, found, conf, fconf)
        partial.unlink()
        starts = load_starts(path, conf)
    else:
        starts = load_starts(path, conf)
        stat = path.stat()
        checked = (str(path.resolve()), stat.st_mtime_ns, stat.st_size, fingerprint(conf))
        stale = [] if checked in _CHECKED else _check(conf, starts, path)
        if stale:
            seeds = ", ".join(str(s.seed) for s in stale)
            raise ConfigError(
                f"failure starts: {len(stale)} of the {len(starts)} in {path} no longer end as collected (reset "
                f"seeds {seeds}): the simulator or the stack changed since; delete the file to collect again"
            )
        _CHECKED.add(checked)
    if not starts:
        raise ConfigError(f"failure starts: {path} holds no fall or collision; run more episodes or share 0")
    log.info("failure starts: %d in %s, %.0f %% of the episodes start from one", len(starts), path, 100 * fconf.share)
    return dataclasses.replace(conf, failure_starts=dataclasses.replace(fconf, path=str(path)))


_CHECKED: set[tuple] = set()
"""The sets this process has replayed already (path, mtime, size, config fingerprint): ``--seeds 0,1,2,3,4``
checks its shared set once, not once per seed."""


def _check(conf, starts: list[FailureStart], path: Path) -> list[FailureStart]:
    log.info("failure starts: checking that the %d in %s still end as collected", len(starts), path)
    return stale_starts(conf, starts, workers=conf.n_envs, progress=conf.progress_bar)


@dataclass(frozen=True)
class _Saved:
    """A start's state after its replay, and what the replay returned."""

    snapshot: env_snapshot.EnvSnapshot
    obs: np.ndarray
    info: dict
    cost: float
    """The safety cost of the replayed ticks."""


class FailureStartWrapper(gym.Wrapper):
    """Starts a ``share`` of the episodes of a :class:`train.train.RandomisedEnv` at a failure start.

    The worker's own randomisation stream (``env.rng``) is put back after a start's seeded reset, so the
    ordinary episodes that follow are those the worker would have drawn anyway. The cost of the replayed
    ticks is taken out of ``info["episode_cost"]`` (the Lagrangian sees only what the policy drove);
    ``info["failure_start"]`` marks such an episode's steps. ``snapshots``: keep the state at each start
    drawn (at most ``max_snapshots``, the least recently drawn dropped first) and restore it at the next
    draws instead of replaying (module docstring); False replays every time.
    """

    def __init__(
        self,
        env: gym.Env,
        starts: list[FailureStart],
        share: float,
        seed: int,
        snapshots: bool = True,
        max_snapshots: int = 32,
    ):
        super().__init__(env)
        if not starts and share > 0.0:
            raise ConfigError("FailureStartWrapper: no starts to draw from")
        self.starts = list(starts)
        self.share = float(share)
        self.rng = np.random.default_rng(seed)
        self._replay_cost = 0.0
        self._active = False
        self.snapshots = bool(snapshots)
        self.max_snapshots = int(max_snapshots)
        self._saved: dict[FailureStart, _Saved] = {}  # insertion order = least recently drawn first
        self.replays = 0
        """Starts re-simulated tick by tick (diagnostic)."""
        self.restores = 0
        """Starts restored from a snapshot (diagnostic)."""

    def reset(self, *, seed: int | None = None, options=None):
        self._replay_cost, self._active = 0.0, False
        if seed is not None:
            self.rng = np.random.default_rng([seed, 1])
            return self.env.reset(seed=seed, options=options)
        if self.starts and self.rng.random() < self.share:
            start = self.starts[int(self.rng.integers(len(self.starts)))]
            result = self._restore(start) if start in self._saved else None
            if result is None:
                result = self.replay(start)
            if result is not None:
                return result
        return self.env.reset(options=options)

    def replay(self, start: FailureStart):
        """Reset to ``start``'s seed and step the zero residual to its start tick; None (logged) when the
        episode ends before it (the config or the simulator changed since the set was collected)."""
        inner = self.env.unwrapped
        worker_rng = inner.rng
        obs, info = self.env.reset(seed=start.seed)
        cost = 0.0
        try:
            for tick in range(start.start_tick):
                obs, _, terminated, truncated, info = self.env.step(ZERO_DELTA)
                cost += float(info["cost"])
                if terminated or truncated:
                    log.warning(
                        "failure start seed %d ended at tick %d before %d", start.seed, tick + 1, start.start_tick
                    )
                    return None
        finally:
            inner.rng = worker_rng
        self.replays += 1
        self._replay_cost, self._active = cost, True
        info = {**info, "failure_start": True}
        if self.snapshots and inner.current is not None:
            self._keep(start, _Saved(env_snapshot.take(inner.current), obs.copy(), copy.deepcopy(info), cost))
        return obs, info

    def _keep(self, start: FailureStart, saved: _Saved) -> None:
        self._saved[start] = saved
        while len(self._saved) > self.max_snapshots:
            del self._saved[next(iter(self._saved))]

    def _restore(self, start: FailureStart):
        """Reset to ``start``'s seed (its world) and restore its snapshot; None (logged, the snapshot
        dropped) if it does not fit, and the caller replays."""
        saved = self._saved.pop(start)
        inner = self.env.unwrapped
        worker_rng = inner.rng
        try:
            self.env.reset(seed=start.seed)
            saved.snapshot.restore(inner.current)
        except env_snapshot.SnapshotError as exc:
            log.warning("failure start seed %d: %s; replaying it", start.seed, exc)
            return None
        finally:
            inner.rng = worker_rng
        inner.episode_cost = saved.cost
        self._saved[start] = saved  # the most recently drawn
        self.restores += 1
        self._replay_cost, self._active = saved.cost, True
        return saved.obs.copy(), copy.deepcopy(saved.info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._active:
            info["failure_start"] = True
            if "episode_cost" in info:
                info["episode_cost"] -= self._replay_cost
        elif terminated or truncated:
            info["failure_start"] = False  # at every episode's end: the monitor's column
        return obs, reward, terminated, truncated, info
