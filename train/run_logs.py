"""A resumed run keeps the logs of the parts before it.

SB3 opens ``progress.csv`` and the VecMonitor's ``monitor.monitor.csv`` for writing, so a run resumed
from a checkpoint would truncate its own history, and ``versions.yaml`` would name only the last commit.
:func:`archive_logs` moves an interrupted part's files to ``<run>/parts/<k>/`` first, with ``resumed_at``
(the checkpoint's step count: the part's rows past it were trained again); :func:`read_progress` reads
the whole run back as one table.
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

log = logging.getLogger(__name__)

LOG_FILES = ("progress.csv", "monitor.monitor.csv", "versions.yaml")
STEPS_COLUMN = "time/total_timesteps"


def archive_logs(run_dir: str | Path, resumed_at: int) -> Path | None:
    """Move the run's current logs to ``parts/<k>/`` (k = 0, 1, ...) before a resume from the checkpoint
    at ``resumed_at`` steps; returns the part's folder, or None when there was nothing to keep."""
    run = Path(run_dir)
    present = [name for name in LOG_FILES if (run / name).exists()]
    if not present:
        return None
    parts = run / "parts"
    part = parts / str(sum(1 for p in parts.iterdir() if p.is_dir()) if parts.exists() else 0)
    part.mkdir(parents=True)
    for name in present:
        (run / name).rename(part / name)
    (part / "resumed_at.json").write_text(json.dumps({"resumed_at_steps": int(resumed_at)}) + "\n")
    log.info("kept the logs before the resume at %d steps in %s", resumed_at, part)
    return part


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def read_progress(run_dir: str | Path) -> list[dict[str, str]]:
    """The run's ``progress.csv`` rows over all its parts, in step order: each archived part's rows up to
    the checkpoint the next part resumed from (the rows after it were trained again), then the current
    file's. Columns a part lacks are absent from its rows."""
    run = Path(run_dir)
    parts = sorted((p for p in (run / "parts").glob("*") if p.is_dir()), key=lambda p: int(p.name))
    rows: list[dict[str, str]] = []
    for part in parts:
        until = json.loads((part / "resumed_at.json").read_text())["resumed_at_steps"]
        rows += [r for r in _rows(part / "progress.csv") if int(float(r[STEPS_COLUMN])) <= until]
    return rows + _rows(run / "progress.csv")
