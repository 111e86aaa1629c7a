"""Episodes in worker processes, with a progress bar: the loop shared by the evaluation and the benches."""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any


def imap_progress(
    fn: Callable[[Any], Any], jobs: Sequence, workers: int, desc: str, progress: bool = True
) -> Iterator[Any]:
    """Yield ``fn(job)`` for every job, in the order they finish: in ``workers`` spawned processes (``fn``
    must be a module-level function), or in this one when ``workers`` <= 1; a tqdm bar on stderr."""
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), file=sys.stderr, disable=not progress, unit="ep", desc=desc)
    try:
        if workers <= 1:
            for job in jobs:
                yield fn(job)
                bar.update(1)
        else:
            with multiprocessing.get_context("spawn").Pool(workers) as pool:
                for result in pool.imap_unordered(fn, jobs):
                    yield result
                    bar.update(1)
    finally:
        bar.close()
