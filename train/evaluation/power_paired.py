"""The odds of passing issue 34's paired safety test, by a candidate's true ratio and by episodes
(``wheelnav power``, the default test).

The test (:mod:`train.evaluation.paired_ratio`): on ``n`` shared seeds, the candidate's falls + collisions
per km over the reference's, R, has a point estimate ≤ ``ratio_max`` (½) and the upper end of its 95 %
interval, bootstrapped over seeds with both controllers' episodes of a seed resampled together, below 1.

The model resamples the reference's own per-episode records (events, distance):

* the reference's run is ``n`` episodes drawn with replacement from its records (each a seed);
* the candidate drives the same episodes (the same distances). A share ``1 - churn`` of its expected
  events sits on the same episodes as the reference's (each of the reference's events kept with
  probability ``ratio × (1 - churn)``); the share ``churn`` falls on other episodes (the events of an
  independently drawn record, each kept with probability ``ratio × churn``). ``churn`` 0 is a
  candidate that only ever avoids the stack's own events (the kind case); 1 a candidate whose events
  are unrelated to the stack's (no help from pairing). Run 8 against the stack on 200 impaired city
  seeds: 4 of its 14 episodes with an event were episodes where the stack had none, a churn near 0.3
  (``wheelnav compare`` on ``docs/records/2026-12-23_impaired_city_*.jsonl``).

Every ratio of a trial shares the trial's draws (common random numbers), so the pass probability can
only fall as the ratio rises. A true ratio of exactly ``ratio_max`` passes the point test about half the
time whatever ``n`` is, so the table also gives the probability that the upper end alone is below 1.
"""

from __future__ import annotations

import logging

import numpy as np

from classic.errors import ConfigError
from train.evaluation.paired_ratio import ratio_of_sums
from train.evaluation.power import PowerConf

log = logging.getLogger(__name__)


def _quantile_hi(stats: np.ndarray, level: float) -> float:
    stats = stats[~np.isnan(stats)]
    if not len(stats):
        return np.nan
    with np.errstate(invalid="ignore"):  # between two +inf resamples: +inf
        hi = float(np.quantile(stats, (1 + level) / 2))
    return np.inf if np.isnan(hi) else hi


def paired_pass_probability(rows: np.ndarray, conf: PowerConf, churn: float = 0.0) -> dict:
    """Per (episodes, ratio): the share of trials passing the paired test (``pass_probability``) and the
    share whose upper end alone is below 1 (``upper_below_1_probability``). ``rows``:
    :func:`train.evaluation.power.event_rows` of the reference."""
    if not 0.0 <= churn <= 1.0:
        raise ConfigError(f"power: churn must lie in [0, 1], got {churn}")
    rng = np.random.default_rng(conf.seed)
    events, km = rows[:, 0], rows[:, 1] / 1000.0
    width = max(int(events.max()), 1)
    table: dict[int, dict[float, float]] = {}
    upper: dict[int, dict[float, float]] = {}
    for n in map(int, conf.episodes):
        passed = np.zeros(len(conf.ratios))
        below = np.zeros(len(conf.ratios))
        for trial in range(conf.trials):
            ref = rng.integers(0, len(rows), size=n)
            elsewhere = rng.integers(0, len(rows), size=n)
            u_same, u_else = rng.random((n, width)), rng.random((n, width))
            real_same = np.arange(width) < events[ref][:, None]
            real_else = np.arange(width) < events[elsewhere][:, None]
            boot = rng.integers(0, n, size=(conf.n_boot, n))
            ev_ref, seed_km = events[ref], km[ref]
            ref_boot, km_boot = ev_ref[boot], seed_km[boot]
            for k, ratio in enumerate(conf.ratios):
                kept = ((u_same < ratio * (1 - churn)) & real_same).sum(axis=1)
                kept += ((u_else < ratio * churn) & real_else).sum(axis=1)
                kept = kept.astype(float)
                point = ratio_of_sums(ev_ref, seed_km, kept, seed_km)
                hi = _quantile_hi(ratio_of_sums(ref_boot, km_boot, kept[boot], km_boot), conf.level)
                below[k] += hi < 1.0
                passed[k] += point <= conf.ratio_max and hi < 1.0
            if (trial + 1) % 50 == 0:
                log.info("paired power: %d episodes, %d / %d trials", n, trial + 1, conf.trials)
        table[n] = {float(r): float(p / conf.trials) for r, p in zip(conf.ratios, passed, strict=True)}
        upper[n] = {float(r): float(b / conf.trials) for r, b in zip(conf.ratios, below, strict=True)}
    return {
        "test": "paired",
        "reference_episodes": len(rows),
        "reference_events": int(events.sum()),
        "reference_km": float(km.sum()),
        "reference_per_km": float(events.sum() / km.sum()),
        "churn": churn,
        "trials": conf.trials,
        "ratio_max": conf.ratio_max,
        "level": conf.level,
        "pass_probability": table,
        "upper_below_1_probability": upper,
    }


def episodes_needed(result: dict, ratio: float, power: float = 0.8, key: str = "pass_probability") -> int | None:
    """The fewest episodes of the grid at which a candidate of true ``ratio`` passes with probability ≥
    ``power`` (``key``: the full test or ``upper_below_1_probability``); None when none of the grid does."""
    for n in sorted(result[key]):
        if result[key][n].get(float(ratio), 0.0) >= power:
            return int(n)
    return None


def format_paired_table(result: dict) -> str:
    """Markdown: one row per ratio, per episode count the pass probability and (in brackets) the
    probability that the upper end alone is below 1."""
    sizes = list(result["pass_probability"])
    ratios = list(result["pass_probability"][sizes[0]])
    lines = [
        f"reference: {result['reference_events']} events in {result['reference_episodes']} episodes, "
        f"{result['reference_km']:.2f} km, {result['reference_per_km']:.2f} per km",
        f"test: paired ratio per km ≤ {result['ratio_max']:g} and the upper end of its "
        f"{100 * result['level']:g} % interval over seeds < 1; churn {result['churn']:g}; "
        f"{result['trials']} trials per cell; cells: P(pass) (P(upper end < 1))",
        "",
        "| candidate events / reference's | " + " | ".join(f"{n} episodes" for n in sizes) + " |",
        "|---|" + "---|" * len(sizes),
    ]
    for r in ratios:
        cells = " | ".join(
            f"{result['pass_probability'][n][r]:.2f} ({result['upper_below_1_probability'][n][r]:.2f})" for n in sizes
        )
        lines.append(f"| {r:g} | {cells} |")
    return "\n".join(lines)
