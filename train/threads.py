"""One BLAS / OpenMP thread per process.

The project runs in parallel by processes (evaluation workers, SubprocVecEnv workers, Ray tasks), and
numpy's OpenBLAS starts a thread per core in each of them by default: on 2 cores, two evaluation
workers then run four busy threads. With one thread each, 20 impaired city episodes on 2 workers took
4 % less CPU (211-222 against 222-230 CPU-seconds, two alternated pairs, records identical;
docs/experiments.md, 2026-12-25 (noon)). These variables are read when numpy is imported, so they must
be set before it is: :func:`default_to_one_thread` at the command line's start, which children inherit.
This module imports nothing heavy.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def default_to_one_thread() -> None:
    """One thread for every :data:`THREAD_VARS` the user has not set (a value set is kept)."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


@contextlib.contextmanager
def one_thread_children() -> Iterator[None]:
    """Processes spawned inside get one thread each, whatever the environment says; restored after."""
    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    os.environ.update(dict.fromkeys(THREAD_VARS, "1"))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
