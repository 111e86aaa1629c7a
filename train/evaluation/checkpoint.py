"""The checkpoint of a long evaluation: ``wheelnav evaluate --episodes-out FILE [--resume]``.

Each episode's full result (every metric the report needs, without the trajectory) is appended to
``FILE.partial`` as soon as it finishes, one JSON line keyed by its job (controller, scenario argument,
user argument, seed), flushed: an interrupted run loses at most the episodes in flight. ``--resume``
reads it and skips the jobs already there; when the run completes, FILE is written in job order (the
same file as an uninterrupted run) and the checkpoint kept beside it, so a later ``--resume`` with more
``--episodes`` runs only the new ones. A line cut short by the interruption is ignored.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TextIO

from classic.errors import ConfigError

log = logging.getLogger(__name__)


def checkpoint_path(episodes_out: str | Path) -> Path:
    """The checkpoint file beside ``--episodes-out FILE``."""
    p = Path(episodes_out)
    return p.with_name(p.name + ".partial")


def job_key(job) -> list:
    """What identifies a job across runs (its position in the job list may change with --episodes); a user
    from a --users file is known by its entry's name."""
    user = job.user if isinstance(job.user, str) else job.user.name
    return [job.controller, job.scenario, user, int(job.seed)]


def load_done(episodes_out: str | Path, jobs: list) -> dict[int, dict]:
    """{job index: result} of the jobs whose results the checkpoint holds (none when it is missing)."""
    path = checkpoint_path(episodes_out)
    if not path.exists():
        log.info("--resume: no checkpoint %s, every episode runs", path)
        return {}
    by_key = {tuple(job_key(j)): j.index for j in jobs}
    done: dict[int, dict] = {}
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"--resume: cannot read {path}: {exc}") from exc
    for n, line in enumerate(lines, 1):
        try:
            entry = json.loads(line)
            key, result = tuple(entry["job"]), dict(entry["result"])
        except (ValueError, KeyError, TypeError):
            log.warning("--resume: %s line %d is not a checkpoint record (cut short?): ignored", path, n)
            continue
        if key in by_key:
            result["index"] = by_key[key]
            done[by_key[key]] = result
    return done


class CheckpointWriter:
    """Appends one finished episode per line to the checkpoint (``write(job, result)``)."""

    def __init__(self, episodes_out: str | Path, resume: bool):
        self.path = checkpoint_path(episodes_out)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            cut = resume and self.path.exists() and not self.path.read_bytes().endswith(b"\n")
            self._fh: TextIO = self.path.open("a" if resume else "w", encoding="utf-8")
            if cut and self.path.stat().st_size:
                self._fh.write("\n")  # end the line the interruption cut short: the next record starts anew
        except OSError as exc:
            raise ConfigError(f"--episodes-out: cannot write {self.path}: {exc}") from exc

    def write(self, job, record: dict) -> None:
        """``record``: the episode's result without its trajectory. Non-finite floats are kept (as JSON's
        NaN / Infinity extension, which json.loads reads back), so a resumed report is the same."""
        self._fh.write(json.dumps({"job": job_key(job), "result": record}) + "\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()
