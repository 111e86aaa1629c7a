"""The odds of passing the safety test (half the reference's events per km) by events and episodes (``wheelnav power``).

The test: a candidate's falls + collisions per km at most ``ratio_max`` (½) of the reference's, with the
two 95 % bootstrap intervals of ``wheelnav evaluate`` disjoint (the candidate's upper end below the
reference's lower end). Disjoint intervals ask for far more than a significant difference, and the
events are rare (16 in 200 episodes of the stack), so before training for it one wants the odds.

The model is a resampling one, built from the reference's own per-episode records (events, distance):

* a reference run of ``n`` episodes is ``n`` episodes drawn with replacement from its records;
* a candidate with ``ratio`` × the reference's events is another ``n`` drawn independently, each of
  whose events is kept with probability ``ratio`` (binomial thinning: the same distances, the same
  clustering of events on the hard episodes, fewer events).

Both intervals are the percentile bootstrap of the ratio estimator Σ events / Σ km, as
:func:`train.evaluation.metrics.bootstrap_ci` with :func:`train.evaluation.metrics.per_km` computes them
(here vectorised).
Within a trial every ratio shares the same draws (common random numbers), so the pass probability can
only fall as the ratio rises. A candidate whose events are not a thinned copy of the stack's (run 8
gains some episodes and loses others) has wider odds; this is the kind case.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError
from train.evaluation.paired import episode_events

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PowerConf:
    """The grid and the test: ``ratios`` (candidate events / reference events, each in [0, 1]),
    ``episodes`` (per controller, each ≥ 1), ``trials`` per cell, ``n_boot`` bootstrap resamples per
    interval, interval ``level``, and ``ratio_max`` (the point estimate the test also asks for)."""

    ratios: tuple[float, ...] = (0.5, 0.4, 0.3, 0.2, 0.1, 0.0)
    episodes: tuple[int, ...] = (200, 400, 800)
    trials: int = 200
    n_boot: int = 2000
    level: float = 0.95
    ratio_max: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.ratios or any(not 0.0 <= r <= 1.0 for r in self.ratios):
            raise ConfigError(f"power: ratios must lie in [0, 1], got {self.ratios}")
        if not self.episodes or any(int(n) < 1 for n in self.episodes):
            raise ConfigError(f"power: episodes must be >= 1, got {self.episodes}")
        if self.trials < 1 or self.n_boot < 1:
            raise ConfigError(f"power: trials and n_boot must be >= 1, got {self.trials}, {self.n_boot}")
        if not 0.0 < self.level < 1.0:
            raise ConfigError(f"power: level must lie in (0, 1), got {self.level}")


def event_rows(records: Sequence[dict]) -> np.ndarray:
    """(events, distance m) per episode of one controller's records; errored episodes are refused, not
    dropped (a power figure over a silently shortened run would be wrong), as is a run with no distance."""
    bad = [r.get("seed") for r in records if r.get("error")]
    if bad:
        raise ConfigError(f"power: {len(bad)} reference episodes errored (seeds {bad[:5]}); re-run them first")
    if not records:
        raise ConfigError("power: no reference episodes")
    rows = np.array([[episode_events(r), float(r["distance_m"])] for r in records], dtype=float)
    if rows[:, 1].sum() <= 0:
        raise ConfigError("power: the reference episodes drove no distance")
    return rows


def per_km_ci(events: np.ndarray, km: np.ndarray, idx: np.ndarray, level: float) -> tuple[float, float]:
    """Percentile interval of Σ events / Σ km over the bootstrap index rows ``idx`` (n_boot × n):
    :func:`train.evaluation.metrics.bootstrap_ci` of :func:`train.evaluation.metrics.per_km`, vectorised."""
    dist = km[idx].sum(axis=1)
    stats = events[idx].sum(axis=1)[dist > 0] / dist[dist > 0]
    if len(stats) == 0:
        return (np.nan, np.nan)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def pass_probability(rows: np.ndarray, conf: PowerConf) -> dict:
    """The share of trials that pass the test, per (episodes, ratio), with the reference's rate and
    interval over its own records. ``rows``: :func:`event_rows` of the reference."""
    rng = np.random.default_rng(conf.seed)
    events, km = rows[:, 0], rows[:, 1] / 1000.0
    own = per_km_ci(events, km, rng.integers(0, len(rows), size=(conf.n_boot, len(rows))), conf.level)
    width = max(int(events.max()), 1)  # the most events one episode holds
    table: dict[int, dict[float, float]] = {}
    for n in map(int, conf.episodes):
        passed = np.zeros(len(conf.ratios))
        for trial in range(conf.trials):
            ref = rng.integers(0, len(rows), size=n)
            ref_lo, _ = per_km_ci(events[ref], km[ref], rng.integers(0, n, size=(conf.n_boot, n)), conf.level)
            ref_rate = events[ref].sum() / km[ref].sum()
            cand = rng.integers(0, len(rows), size=n)
            # one uniform per event of each drawn episode: event j of episode i is kept when u < ratio
            u = rng.random((n, width))
            real = np.arange(width) < events[cand][:, None]
            boot = rng.integers(0, n, size=(conf.n_boot, n))
            for k, ratio in enumerate(conf.ratios):
                kept = ((u < ratio) & real).sum(axis=1)
                rate = kept.sum() / km[cand].sum()
                _, hi = per_km_ci(kept.astype(float), km[cand], boot, conf.level)
                passed[k] += rate <= conf.ratio_max * ref_rate and hi < ref_lo
            if (trial + 1) % 50 == 0:
                log.info("power: %d episodes, %d / %d trials", n, trial + 1, conf.trials)
        table[n] = {float(r): float(p / conf.trials) for r, p in zip(conf.ratios, passed, strict=True)}
    return {
        "reference_episodes": len(rows),
        "reference_events": int(events.sum()),
        "reference_km": float(km.sum()),
        "reference_per_km": float(events.sum() / km.sum()),
        "reference_per_km_ci": list(own),
        "trials": conf.trials,
        "ratio_max": conf.ratio_max,
        "level": conf.level,
        "pass_probability": table,
    }


def format_table(result: dict) -> str:
    """A markdown table: one row per ratio, one column per episode count, cells the pass probability."""
    sizes = list(result["pass_probability"])
    ratios = list(result["pass_probability"][sizes[0]])
    lo, hi = result["reference_per_km_ci"]
    lines = [
        f"reference: {result['reference_events']} events in {result['reference_episodes']} episodes, "
        f"{result['reference_km']:.2f} km, {result['reference_per_km']:.2f} [{lo:.2f}, {hi:.2f}] per km",
        f"test: candidate ≤ {result['ratio_max']:g} × reference per km and its "
        f"{100 * result['level']:g} % interval below the reference's; "
        f"{result['trials']} trials per cell",
        "",
        "| candidate events / reference's | " + " | ".join(f"{n} episodes" for n in sizes) + " |",
        "|---|" + "---|" * len(sizes),
    ]
    for r in ratios:
        cells = " | ".join(f"{result['pass_probability'][n][r]:.2f}" for n in sizes)
        lines.append(f"| {r:g} | {cells} |")
    return "\n".join(lines)
