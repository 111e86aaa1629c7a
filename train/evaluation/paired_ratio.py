"""The paired safety ratio: one controller's falls + collisions per km over another's, on the same seeds.

Issue 34's primary comparison. For two controllers run on the same seeded episodes (``wheelnav evaluate``
runs every controller on episode seed S + i), the ratio is

    R = (Σ events_other / Σ km_other) / (Σ events_reference / Σ km_reference)

over their shared episodes (events: falls + collisions). Its 95 % interval is a percentile bootstrap
over *seeds*: each resample draws seeds with replacement and takes both controllers' episodes of every
drawn seed together, so the pairing (the same world, user and noise) is kept inside the interval; two
independent bootstraps would throw it away and give a far wider interval. Beside it stands the exact
sign test on episodes (:func:`train.evaluation.paired.compare`: episodes where only one of the two had a
fall or collision).

A resample in which the reference has no event has no finite ratio: it counts as +inf when the other
controller has one (the upper end is then honest about it) and is left out when neither has
(``undefined_resamples`` says how many). With few events the percentile bootstrap degenerates: 0 events
against 1 gives [0, 0], every resample that has the one event giving 0 and the others none. Beside it
stands the exact conditional interval of a ratio of two Poisson rates (Clopper-Pearson on the other
controller's share of all events, given their total): it ignores the pairing, so it is wider than a
paired interval can be, but it is never narrower than the evidence. When more than (1 - level) / 2 of
the resamples have no ratio the bootstrap's interval is not reported (``ratio_table``: "too few events").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

from classic.errors import ConfigError
from train.evaluation.paired import PairedCount, by_controller, episode_events, had_event, sign_test_p


@dataclass(frozen=True)
class PairedRatio:
    """``other`` against ``reference`` on ``episodes`` shared episodes over ``seeds`` distinct seeds:
    events (falls + collisions) and km of each, the ratio of their rates per km (None when the
    reference has no event), its ``level`` bootstrap interval over seeds, and the sign test on
    episodes with an event (``events.gained``: only ``other`` had one; ``lost``: only ``reference``)."""

    reference: str
    other: str
    episodes: int
    seeds: int
    events_reference: int
    events_other: int
    km_reference: float
    km_other: float
    ratio: float | None
    ratio_ci: tuple[float, float]
    ratio_ci_exact: tuple[float, float]
    """The exact conditional interval (unpaired, conservative; module docstring)."""
    level: float
    n_boot: int
    undefined_resamples: int
    events: PairedCount

    def as_dict(self) -> dict:
        return asdict(self)


def ratio_of_sums(ev_ref: np.ndarray, km_ref: np.ndarray, ev_oth: np.ndarray, km_oth: np.ndarray) -> np.ndarray:
    """R of each row (the last axis summed): +inf where only the reference's events are 0, NaN where both are
    (or where a controller drove no distance)."""
    rate_ref = _rate(ev_ref.sum(axis=-1), km_ref.sum(axis=-1))
    rate_oth = _rate(ev_oth.sum(axis=-1), km_oth.sum(axis=-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(
            rate_ref > 0, rate_oth / np.where(rate_ref > 0, rate_ref, 1.0), np.where(rate_oth > 0, np.inf, np.nan)
        )


def _rate(events: np.ndarray, km: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(km > 0, events / np.where(km > 0, km, 1.0), np.nan)


def exact_ratio_interval(
    events_reference: int, km_reference: float, events_other: int, km_other: float, level: float = 0.95
) -> tuple[float, float]:
    """The exact conditional ``level`` interval of (rate_other / rate_reference), events Poisson: given
    n = both controllers' events, the other's count is Binomial(n, p) with p = R km_o / (R km_o + km_r);
    Clopper-Pearson on p, mapped to R. (0, inf) when there is no event at all."""
    n, x = int(events_reference + events_other), int(events_other)
    if n == 0 or km_reference <= 0 or km_other <= 0:
        return 0.0, float(np.inf)
    a = (1.0 - level) / 2.0
    p_lo = 0.0 if x == 0 else float(stats.beta.ppf(a, x, n - x + 1))
    p_hi = 1.0 if x == n else float(stats.beta.ppf(1.0 - a, x + 1, n - x))
    scale = km_reference / km_other

    def to_ratio(p: float) -> float:
        return float(np.inf) if p >= 1.0 else p / (1.0 - p) * scale

    return to_ratio(p_lo), to_ratio(p_hi)


def bootstrap_ratio(
    per_seed: np.ndarray, rng: np.random.Generator, n_boot: int = 2000, level: float = 0.95
) -> tuple[tuple[float, float], int]:
    """Percentile interval of R over seeds resampled with replacement. ``per_seed``: (seeds, 4) rows of
    (events_reference, km_reference, events_other, km_other); returns the interval and the number of
    resamples with no ratio (neither controller had an event), left out."""
    idx = rng.integers(0, len(per_seed), size=(n_boot, len(per_seed)))
    cols = [per_seed[:, j][idx] for j in range(4)]
    stats = ratio_of_sums(*cols)
    finite_or_inf = stats[~np.isnan(stats)]
    if len(finite_or_inf) == 0:
        return (np.nan, np.nan), n_boot
    with np.errstate(invalid="ignore"):  # interpolating between two +inf resamples: +inf, not NaN
        ends = np.quantile(finite_or_inf, [(1 - level) / 2, (1 + level) / 2])
    lo, hi = (float(np.inf) if np.isnan(e) else float(e) for e in ends)
    return (lo, hi), int(n_boot - len(finite_or_inf))


def paired_ratio(
    records: list[dict] | dict,
    reference: str,
    other: str,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> PairedRatio:
    """R of ``other`` over ``reference`` on their shared episodes (``records`` or their
    :func:`train.evaluation.paired.by_controller` index; errored episodes left out), with its interval
    bootstrapped over seeds (``seed`` seeds the resampling) and the sign test on episodes."""
    index = records if isinstance(records, dict) else by_controller(records)
    for name in (reference, other):
        if name not in index:
            raise ConfigError(f"no episodes of controller {name!r} (have: {', '.join(sorted(index))})")
    shared = sorted(set(index[reference]) & set(index[other]))
    if not shared:
        raise ConfigError(f"{reference!r} and {other!r} share no episode (scenario, user, seed)")
    by_seed: dict[int, np.ndarray] = {}
    gained = lost = 0
    for key in shared:
        r, o = index[reference][key], index[other][key]
        row = np.array([episode_events(r), r["distance_m"] / 1000.0, episode_events(o), o["distance_m"] / 1000.0])
        by_seed[key[2]] = by_seed.get(key[2], 0.0) + row
        gained += had_event(o) and not had_event(r)
        lost += had_event(r) and not had_event(o)
    per_seed = np.array([by_seed[s] for s in sorted(by_seed)], dtype=float)
    total = per_seed.sum(axis=0)
    point = float(ratio_of_sums(*(total[j] for j in range(4))))
    ci, undefined = bootstrap_ratio(per_seed, np.random.default_rng(seed), n_boot, level)
    return PairedRatio(
        reference=reference,
        other=other,
        episodes=len(shared),
        seeds=len(per_seed),
        events_reference=int(total[0]),
        events_other=int(total[2]),
        km_reference=float(total[1]),
        km_other=float(total[3]),
        ratio=None if np.isnan(point) or np.isinf(point) else point,
        ratio_ci=ci,
        ratio_ci_exact=exact_ratio_interval(int(total[0]), float(total[1]), int(total[2]), float(total[3]), level),
        level=level,
        n_boot=n_boot,
        undefined_resamples=undefined,
        events=PairedCount(gained, lost, sign_test_p(gained, lost)),
    )


def paired_ratios(records: list[dict], reference: str, seed: int = 0) -> list[PairedRatio]:
    """Every other controller in ``records`` against ``reference`` (order first seen), each on the
    episodes it shares with the reference."""
    names = list(dict.fromkeys(r["controller"] for r in records))
    if reference not in names:
        raise ConfigError(f"no episodes of controller {reference!r} (have: {', '.join(names)})")
    index = by_controller(records)
    return [paired_ratio(index, reference, n, seed=seed) for n in names if n != reference]


def ratio_table(ratios: list[PairedRatio]) -> str:
    """The ratios as a Markdown table (lower is safer; the issue's target: ≤ 0.5 with the upper end < 1).
    The bootstrap's interval is replaced by "too few events" when too many of its resamples have no ratio
    (module docstring); the exact interval stands beside it."""
    head = (
        "| controller | against | episodes (seeds) | falls + collisions | km | ratio per km [95 % CI, seeds] "
        "| exact interval (unpaired) | episodes with an event gained / lost | sign test p |\n" + "|---" * 9 + "|"
    )
    rows = []
    for c in ratios:
        point = "-" if c.ratio is None else f"{c.ratio:.2f}"
        if c.undefined_resamples > (1.0 - c.level) / 2.0 * c.n_boot:
            share = 100.0 * c.undefined_resamples / c.n_boot
            ci = f"(too few events: {share:.0f} % of the resamples have none)"
        else:
            ci = f"[{c.ratio_ci[0]:.2f}, {c.ratio_ci[1]:.2f}]"
        lo, hi = c.ratio_ci_exact
        rows.append(
            f"| {c.other} | {c.reference} | {c.episodes} ({c.seeds}) | {c.events_other} vs {c.events_reference} "
            f"| {c.km_other:.1f} vs {c.km_reference:.1f} | {point} {ci} | [{lo:.2f}, {hi:.2f}] "
            f"| +{c.events.gained} / -{c.events.lost} | {c.events.p:.3g} |"
        )
    return "\n".join([head, *rows])
