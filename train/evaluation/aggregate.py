"""Across training seeds: interquartile mean, stratified bootstrap intervals, probability of improvement,
and the median seed (``wheelnav aggregate``).

The estimators follow google-research/rliable (Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice"), implemented here because the ``rliable`` package (1.2.0) installs from PyPI but
does not import on this stack: its dependency ``arch`` 7.2 fails against pandas 3 (``deprecate_kwarg``).
Scores are a (runs, tasks) array: one row per training seed, one column per task (a scenario).

* :func:`iqm`: the mean of the middle 50 % of all runs × tasks scores (rliable ``aggregate_iqm``:
  ``scipy.stats.trim_mean(scores, 0.25, axis=None)``, a quarter cut from each end).
* :func:`stratified_bootstrap_ci`: percentile interval of a statistic when, in every resample, each
  task's runs are drawn with replacement within that task (rliable ``StratifiedBootstrap``).
* :func:`probability_of_improvement`: P(X > Y) + ½ P(X = Y) for a run X of one recipe and a run Y of
  the other on the same task, averaged over tasks (the Mann-Whitney U over m n; rliable
  ``probability_of_improvement``); its interval resamples both recipes' runs independently within each
  task (``StratifiedIndependentBootstrap``).

:func:`median_run`: the run to ship is the median seed, not the best.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from scipy.stats import trim_mean

from classic.errors import ConfigError


def _scores(scores) -> np.ndarray:
    a = np.asarray(scores, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.size == 0 or not np.isfinite(a).all():
        raise ConfigError(f"aggregate: scores must be a non-empty (runs, tasks) array of finite values, got {a.shape}")
    return a


def iqm(scores) -> float:
    """Interquartile mean of all runs × tasks scores (module docstring)."""
    return float(trim_mean(_scores(scores), proportiontocut=0.25, axis=None))


def stratified_bootstrap_ci(
    scores,
    stat: Callable[[np.ndarray], float],
    rng: np.random.Generator,
    reps: int = 2000,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile interval of ``stat`` with each task's runs resampled within the task."""
    a = _scores(scores)
    runs, tasks = a.shape
    stats = np.empty(reps)
    cols = np.arange(tasks)
    for i in range(reps):
        stats[i] = stat(a[rng.integers(0, runs, size=(runs, tasks)), cols])
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def probability_of_improvement(x, y) -> float:
    """P(X > Y) + ½ P(X = Y) per task, averaged over tasks; ``x``: (m, tasks), ``y``: (n, tasks), higher
    is better (negate scores where lower is better)."""
    x, y = _scores(x), _scores(y)
    if x.shape[1] != y.shape[1]:
        raise ConfigError(f"probability of improvement: {x.shape[1]} tasks against {y.shape[1]}")
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(gt + 0.5 * eq))


def probability_of_improvement_ci(
    x, y, rng: np.random.Generator, reps: int = 2000, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of :func:`probability_of_improvement`, both recipes' runs resampled
    independently within each task."""
    x, y = _scores(x), _scores(y)
    cols_x, cols_y = np.arange(x.shape[1]), np.arange(y.shape[1])
    stats = np.empty(reps)
    for i in range(reps):
        bx = x[rng.integers(0, len(x), size=x.shape), cols_x]
        by = y[rng.integers(0, len(y), size=y.shape), cols_y]
        stats[i] = probability_of_improvement(bx, by)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def median_run(scores: Mapping[str, float]) -> str:
    """The run whose score is the median: with an even count the lower of the two middle ones (sorted
    by score, then by name, so a tie is broken the same way every time). ``scores``: run -> one number."""
    if not scores:
        raise ConfigError("median run: no runs")
    bad = [k for k, v in scores.items() if v is None or not np.isfinite(v)]
    if bad:
        raise ConfigError(f"median run: no finite score for {', '.join(map(str, bad))}")
    ordered = sorted(scores, key=lambda k: (scores[k], k))
    return ordered[(len(ordered) - 1) // 2]
